// Minimal RAII over the HDF5 C API (hid_t handles) shared by snapshots and checkpoints.
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "io/durable.hpp"
#include "io/snapshot_io.hpp"

namespace hf::h5 {

// HDF5's reason for the last failure, one line (the innermost message of its error stack), and
// the stack cleared. HDF5's own printing of the stack is off unless HOPPERFLOW_HDF5_ERRORS=1.
std::string reason();
void configure_error_printing();

class Handle {
 public:
  Handle(hid_t h, herr_t (*close)(hid_t), const std::string& what) : h_(h), close_(close) {
    if (h_ < 0) throw IoError("HDF5: cannot " + what + reason());
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  ~Handle() {
    if (h_ >= 0) close_(h_);
  }
  operator hid_t() const { return h_; }
  // Closes now, checking the result (a destructor cannot report a failed close).
  void close(const std::string& what) {
    const hid_t h = h_;
    h_ = -1;
    if (h >= 0 && close_(h) < 0) throw IoError("HDF5: cannot close " + what + reason());
  }

 private:
  hid_t h_;
  herr_t (*close_)(hid_t);
};

// Opens a hopperflow HDF5 file for reading: the whole file is read, its digest verified
// (durable.hpp; any damaged byte is an IoError naming the file) and HDF5 opens the verified bytes
// from memory. *had_digest (if given) says whether the file has one (older files do not).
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
bool has_attr(hid_t obj, const std::string& name);
std::string read_attr_string(hid_t obj, const std::string& name);

// Builds the file in memory via `fill(file)`, seals it with its digest and writes it durably
// (durable::write_file: path.tmp, checked writes, fsync, rename, directory fsync). `site` names
// the write for fault injection. Throws IoError (durable::WriteError for a failed write).
std::string build_image(const std::function<void(hid_t)>& fill);
template <class F>
void write_atomically(const std::string& path, F&& fill, std::string_view site) {
  const std::string image = build_image(std::function<void(hid_t)>(std::forward<F>(fill)));
  durable::write_file(path, image, site);
}

}  // namespace hf::h5
