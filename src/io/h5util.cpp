#include "io/h5util.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

namespace hf::h5 {

namespace {
herr_t collect_reason(unsigned n, const H5E_error2_t* e, void* out) {
  auto* s = static_cast<std::string*>(out);
  if (n == 0 && e->desc && *e->desc) {  // the innermost entry says what went wrong
    *s = e->desc;
    char minor[128] = "";
    if (H5Eget_msg(e->min_num, nullptr, minor, sizeof minor) > 0 && *minor && *s != minor)
      *s += std::string(" (") + minor + ")";
  }
  return 0;
}
}  // namespace

std::string reason() {
  std::string s;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, collect_reason, &s);
  H5Eclear2(H5E_DEFAULT);
  return s.empty() ? std::string() : ": " + s;
}

void configure_error_printing() {
  static const bool once = [] {
    const char* v = std::getenv("HOPPERFLOW_HDF5_ERRORS");
    if (!(v && std::string(v) == "1")) H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    return true;
  }();
  (void)once;
}

std::string build_image(const std::function<void(hid_t)>& fill) {
  configure_error_printing();
  static std::atomic<unsigned long> serial{0};
  // The core driver without a backing store: the file lives in memory until it is written out
  // whole, so every write to disk is one checked write (durable.hpp).
  const std::string name = "hopperflow-image-" + std::to_string(serial++);
  Handle fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose, "make file-creation properties");
  if (H5Pset_userblock(fcpl, durable::kUserBlock) < 0)
    throw IoError("HDF5: cannot reserve the digest block" + reason());
  Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "make file-access properties");
  if (H5Pset_fapl_core(fapl, 1 << 20, 0) < 0)
    throw IoError("HDF5: no in-memory file driver" + reason());
  Handle f(H5Fcreate(name.c_str(), H5F_ACC_TRUNC, fcpl, fapl), H5Fclose, "create a file in memory");
  fill(static_cast<hid_t>(f));
  if (H5Fflush(f, H5F_SCOPE_GLOBAL) < 0) throw IoError("HDF5: cannot flush the file" + reason());
  const ssize_t n = H5Fget_file_image(f, nullptr, 0);
  if (n <= 0) throw IoError("HDF5: cannot get the file's image" + reason());
  // The core driver's image starts at the superblock (the file's base address is the end of
  // the user block), so the digest block goes in front of it.
  std::string image(durable::kUserBlock + static_cast<std::size_t>(n), '\0');
  if (H5Fget_file_image(f, image.data() + durable::kUserBlock, static_cast<std::size_t>(n)) != n)
    throw IoError("HDF5: cannot copy the file's image" + reason());
  f.close("the file in memory");
  durable::seal(image);
  return image;
}

Handle open_file(const std::string& path) {
  configure_error_printing();
  if (!std::filesystem::exists(path)) throw IoError("no such file: " + path);
  std::string bytes = durable::read_file(path);
  durable::verify(bytes);  // throws for a damaged or unverifiable file
  // HDF5 opens the verified bytes (after the digest block: the core driver's image starts at
  // the superblock), not the file again, so what is read is what was checked.
  const std::size_t skip = durable::kUserBlock;
  Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "make file-access properties");
  if (H5Pset_fapl_core(fapl, 1 << 20, 0) < 0 ||
      H5Pset_file_image(fapl, bytes.data() + skip, bytes.size() - skip) < 0)
    throw IoError("HDF5: cannot open " + path + " from memory" + reason());
  static std::atomic<unsigned long> serial{0};
  const std::string name = "hopperflow-read-" + std::to_string(serial++);
  return Handle(H5Fopen(name.c_str(), H5F_ACC_RDONLY, fapl), H5Fclose,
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
    throw IoError("HDF5: cannot write dataset " + name + reason());
  set.close("dataset " + name);  // a close that fails (its filters run here) is an error too
}

std::uint64_t rows_of(hid_t file, const std::string& name, std::uint64_t cols) {
  if (H5Lexists(file, name.c_str(), H5P_DEFAULT) <= 0) throw IoError("missing dataset " + name);
  Handle set(H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose, "open dataset " + name);
  Handle space(H5Dget_space(set), H5Sclose, "get dataspace of " + name);
  // hopperflow writes rank 1 (one column) or rank 2 (rows x columns); any other rank (a scalar,
  // or 3 dimensions, which would not fit dims[]) is a damaged or foreign file.
  const int nd = H5Sget_simple_extent_ndims(space);
  if (nd != 1 && nd != 2)
    throw IoError("dataset " + name + " has " + std::to_string(nd) +
                  " dimensions, expected 1 or 2" + reason());
  hsize_t dims[2] = {0, 1};
  H5Sget_simple_extent_dims(space, dims, nullptr);
  const std::uint64_t c = nd == 2 ? dims[1] : 1;
  if (c != cols)
    throw IoError("dataset " + name + " has " + std::to_string(c) + " columns, expected " +
                  std::to_string(cols));
  // The caller allocates rows x cols elements: a size field damaged to a huge number must be an
  // error, not an allocation of terabytes. What the file stores bounds what it can hold (deflate
  // packs at most about 1032:1; 4096 allows for that and for small datasets left unwritten).
  Handle type(H5Dget_type(set), H5Tclose, "get type of " + name);
  const double bytes = static_cast<double>(dims[0]) * static_cast<double>(c) *
                       static_cast<double>(H5Tget_size(type));
  const double stored = static_cast<double>(H5Dget_storage_size(set));
  if (bytes > 4096.0 * stored + (1 << 20))
    throw IoError("dataset " + name + " claims " + std::to_string(dims[0]) + " rows (" +
                  std::to_string(bytes) + " bytes) but stores " + std::to_string(stored) +
                  " bytes: damaged");
  return dims[0];
}

void read_array(hid_t file, const std::string& name, hid_t type, void* out) {
  Handle set(H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose, "open dataset " + name);
  Handle space(H5Dget_space(set), H5Sclose, "get dataspace of " + name);
  if (H5Sget_simple_extent_npoints(space) == 0) return;
  if (H5Dread(set, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out) < 0)
    throw IoError("HDF5: cannot read dataset " + name + reason());
}

namespace {
void write_attr(hid_t obj, const std::string& name, hid_t type, const void* v) {
  Handle space(H5Screate(H5S_SCALAR), H5Sclose, "make scalar space");
  Handle a(H5Acreate2(obj, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
           "create attribute " + name);
  if (H5Awrite(a, type, v) < 0) throw IoError("HDF5: cannot write attribute " + name + reason());
}
void read_attr(hid_t obj, const std::string& name, hid_t type, void* v) {
  if (H5Aexists(obj, name.c_str()) <= 0) throw IoError("missing attribute " + name);
  Handle a(H5Aopen(obj, name.c_str(), H5P_DEFAULT), H5Aclose, "open attribute " + name);
  if (H5Aread(a, type, v) < 0) throw IoError("HDF5: cannot read attribute " + name + reason());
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
bool has_attr(hid_t obj, const std::string& name) {
  return H5Aexists(obj, name.c_str()) > 0;
}
std::string read_attr_string(hid_t obj, const std::string& name) {
  if (H5Aexists(obj, name.c_str()) <= 0) throw IoError("missing attribute " + name);
  Handle a(H5Aopen(obj, name.c_str(), H5P_DEFAULT), H5Aclose, "open attribute " + name);
  Handle t(H5Aget_type(a), H5Tclose, "get attribute type");
  std::string s(H5Tget_size(t), '\0');
  if (H5Aread(a, t, s.data()) < 0) throw IoError("HDF5: cannot read attribute " + name + reason());
  while (!s.empty() && s.back() == '\0') s.pop_back();
  return s;
}

}  // namespace hf::h5
