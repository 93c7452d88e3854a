// Minimal RAII over the HDF5 C API (hid_t handles) shared by snapshots and checkpoints.
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <string>
#include <vector>

#include "snapshot_io.hpp"

namespace hf::h5 {

class Handle {
 public:
  Handle(hid_t h, herr_t (*close)(hid_t), const std::string& what) : h_(h), close_(close) {
    if (h_ < 0) throw IoError("HDF5: cannot " + what);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  ~Handle() {
    if (h_ >= 0) close_(h_);
  }
  operator hid_t() const { return h_; }

 private:
  hid_t h_;
  herr_t (*close_)(hid_t);
};

Handle create_file(const std::string& path);
Handle open_file(const std::string& path);

void write_array(hid_t file, const std::string& name, hid_t type, const void* data,
                 std::uint64_t rows, std::uint64_t cols);
// How a dataset is stored: its type in the file (-1: the memory type; HDF5 converts, e.g.
// doubles stored as IEEE float32), and for a chunked dataset (one chunk of all rows) the shuffle
// and deflate filters (deflate 1-9; 0 = none) and the Fletcher32 checksum, which every read
// verifies (a damaged chunk fails to read instead of giving wrong numbers).
struct StorageOptions {
  hid_t file_type = -1;
  int deflate = 0;
  bool shuffle = false;
  bool fletcher32 = false;
};
void write_array(hid_t file, const std::string& name, hid_t type, const void* data,
                 std::uint64_t rows, std::uint64_t cols, const StorageOptions& how);
// Returns rows; cols must match. Reads into `out` (resized by the caller via rows_of()).
std::uint64_t rows_of(hid_t file, const std::string& name, std::uint64_t cols);
void read_array(hid_t file, const std::string& name, hid_t type, void* out);

void write_attr_double(hid_t obj, const std::string& name, double v);
void write_attr_int(hid_t obj, const std::string& name, std::int64_t v);
void write_attr_string(hid_t obj, const std::string& name, const std::string& v);
double read_attr_double(hid_t obj, const std::string& name);
std::int64_t read_attr_int(hid_t obj, const std::string& name);
std::string read_attr_string(hid_t obj, const std::string& name);

// Writes via `fill(file)` into path.tmp, fsyncs, renames onto path, fsyncs the directory.
template <class F>
void write_atomically(const std::string& path, F&& fill);
void commit_file(const std::string& tmp, const std::string& path);

template <class F>
void write_atomically(const std::string& path, F&& fill) {
  const std::string tmp = path + ".tmp";
  {
    Handle f = create_file(tmp);
    fill(static_cast<hid_t>(f));
  }
  commit_file(tmp, path);
}

}  // namespace hf::h5
