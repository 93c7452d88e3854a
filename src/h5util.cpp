#include "h5util.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>

namespace hf::h5 {

Handle create_file(const std::string& path) {
  return Handle(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose,
                "create " + path);
}

Handle open_file(const std::string& path) {
  if (!std::filesystem::exists(path)) throw IoError("no such file: " + path);
  return Handle(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose,
                "open " + path + " (not an HDF5 file, or damaged)");
}

void write_array(hid_t file, const std::string& name, hid_t type, const void* data,
                 std::uint64_t rows, std::uint64_t cols) {
  write_array(file, name, type, data, rows, cols, StorageOptions{});
}

void write_array(hid_t file, const std::string& name, hid_t type, const void* data,
                 std::uint64_t rows, std::uint64_t cols, const StorageOptions& how) {
  hsize_t dims[2] = {rows, cols};
  const int rank = cols > 1 ? 2 : 1;
  Handle space(H5Screate_simple(rank, dims, nullptr), H5Sclose, "make dataspace");
  Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, "make dataset properties");
  // An empty dataset cannot be chunked; it has nothing to compress or check either.
  if (rows > 0 && (how.deflate > 0 || how.shuffle || how.fletcher32)) {
    if (H5Pset_chunk(dcpl, rank, dims) < 0) throw IoError("HDF5: cannot chunk dataset " + name);
    if (how.fletcher32 && H5Pset_fletcher32(dcpl) < 0)
      throw IoError("HDF5: no Fletcher32 filter for dataset " + name);
    if (how.shuffle && H5Pset_shuffle(dcpl) < 0)
      throw IoError("HDF5: no shuffle filter for dataset " + name);
    if (how.deflate > 0 && H5Pset_deflate(dcpl, static_cast<unsigned>(how.deflate)) < 0)
      throw IoError("HDF5: no deflate filter for dataset " + name);
  }
  const hid_t ftype = how.file_type >= 0 ? how.file_type : type;
  Handle set(H5Dcreate2(file, name.c_str(), ftype, space, H5P_DEFAULT, dcpl, H5P_DEFAULT), H5Dclose,
             "create dataset " + name);
  if (rows > 0 && H5Dwrite(set, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
    throw IoError("HDF5: cannot write dataset " + name);
}

std::uint64_t rows_of(hid_t file, const std::string& name, std::uint64_t cols) {
  if (H5Lexists(file, name.c_str(), H5P_DEFAULT) <= 0) throw IoError("missing dataset " + name);
  Handle set(H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose, "open dataset " + name);
  Handle space(H5Dget_space(set), H5Sclose, "get dataspace of " + name);
  hsize_t dims[2] = {0, 1};
  const int nd = H5Sget_simple_extent_dims(space, dims, nullptr);
  const std::uint64_t c = nd == 2 ? dims[1] : 1;
  if (c != cols)
    throw IoError("dataset " + name + " has " + std::to_string(c) + " columns, expected " +
                  std::to_string(cols));
  return dims[0];
}

void read_array(hid_t file, const std::string& name, hid_t type, void* out) {
  Handle set(H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose, "open dataset " + name);
  Handle space(H5Dget_space(set), H5Sclose, "get dataspace of " + name);
  if (H5Sget_simple_extent_npoints(space) == 0) return;
  if (H5Dread(set, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out) < 0)
    throw IoError("HDF5: cannot read dataset " + name);
}

namespace {
void write_attr(hid_t obj, const std::string& name, hid_t type, const void* v) {
  Handle space(H5Screate(H5S_SCALAR), H5Sclose, "make scalar space");
  Handle a(H5Acreate2(obj, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
           "create attribute " + name);
  if (H5Awrite(a, type, v) < 0) throw IoError("HDF5: cannot write attribute " + name);
}
void read_attr(hid_t obj, const std::string& name, hid_t type, void* v) {
  if (H5Aexists(obj, name.c_str()) <= 0) throw IoError("missing attribute " + name);
  Handle a(H5Aopen(obj, name.c_str(), H5P_DEFAULT), H5Aclose, "open attribute " + name);
  if (H5Aread(a, type, v) < 0) throw IoError("HDF5: cannot read attribute " + name);
}
}  // namespace

void write_attr_double(hid_t obj, const std::string& name, double v) {
  write_attr(obj, name, H5T_NATIVE_DOUBLE, &v);
}
void write_attr_int(hid_t obj, const std::string& name, std::int64_t v) {
  write_attr(obj, name, H5T_NATIVE_INT64, &v);
}
void write_attr_string(hid_t obj, const std::string& name, const std::string& v) {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose, "copy string type");
  H5Tset_size(type, v.size() + 1);
  write_attr(obj, name, type, v.c_str());
}
double read_attr_double(hid_t obj, const std::string& name) {
  double v = 0;
  read_attr(obj, name, H5T_NATIVE_DOUBLE, &v);
  return v;
}
std::int64_t read_attr_int(hid_t obj, const std::string& name) {
  std::int64_t v = 0;
  read_attr(obj, name, H5T_NATIVE_INT64, &v);
  return v;
}
std::string read_attr_string(hid_t obj, const std::string& name) {
  if (H5Aexists(obj, name.c_str()) <= 0) throw IoError("missing attribute " + name);
  Handle a(H5Aopen(obj, name.c_str(), H5P_DEFAULT), H5Aclose, "open attribute " + name);
  Handle t(H5Aget_type(a), H5Tclose, "get attribute type");
  std::string s(H5Tget_size(t), '\0');
  if (H5Aread(a, t, s.data()) < 0) throw IoError("HDF5: cannot read attribute " + name);
  while (!s.empty() && s.back() == '\0') s.pop_back();
  return s;
}

void commit_file(const std::string& tmp, const std::string& path) {
  const int fd = ::open(tmp.c_str(), O_RDONLY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0)
    throw IoError("cannot rename " + tmp + " to " + path);
  const auto dir = std::filesystem::path(path).parent_path();
  const int dfd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

}  // namespace hf::h5
