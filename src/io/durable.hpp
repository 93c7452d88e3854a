// Durable files, as SQLite treats its own: every byte written is checked (write, fsync, close),
// a file appears under its final name only by rename after all of it is on disk, the directory
// is fsynced after the rename, and a failure removes the temporary file and throws IoError with
// the reason (errno's text). Every failure path can be injected for the tests (IoFaults).
//
// Whole-file digests: hopperflow's HDF5 files (snapshots, checkpoints) start with a 512-byte
// HDF5 user block that HDF5 itself ignores. Its first 24 bytes hold the magic "HFDIGEST", the
// file's length and the CRC-32 (zlib) of every byte after the block; the rest of the block is
// zero. A reader checks all of it, so any damaged byte of the file is detected.
#pragma once

#include <cstdint>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include "io/snapshot_io.hpp"  // IoError

namespace hf::durable {

// Thrown for a failed write (disk full, I/O error): the run stops with exit code 5 (README).
struct WriteError : IoError {
  using IoError::IoError;
};

// Test-only fault injection, read once from HOPPERFLOW_TEST_FAIL_WRITE = "SITE:N[,SITE:N...]":
// the N-th (from 1) write at SITE fails as if the disk were full (ENOSPC), after writing half of
// its bytes. SITE "any" counts every write. Sites: checkpoint, snapshot, text (scene.toml,
// run.json, summary.json, vtk), csv (diagnostics/discharge rows), log.
bool injected_fault(std::string_view site);

// Writes `bytes` to path + ".tmp", fsyncs it, renames it onto `path`, fsyncs the directory.
// Throws WriteError (the temporary file removed, `path` untouched) on any failure. With
// `keep_previous`, the file being replaced stays there (hard link, then rename, so `path` exists
// at every instant).
void write_file(const std::string& path, std::string_view bytes, std::string_view site,
                const std::string& keep_previous = {});

// Reads a whole file. Throws IoError naming the file and errno's reason.
std::string read_file(const std::string& path);

constexpr std::size_t kUserBlock = 512;
// Fills the user block of an HDF5 image (image.size() > kUserBlock) with its digest.
void seal(std::string& image);
// Checks the digest of a file's bytes; throws IoError saying what is damaged. A file without a
// digest (it starts with HDF5's own signature: written by another program, or by a hopperflow
// from before digests existed) is refused too, since nothing could tell its damage from data.
void verify(std::string_view bytes);

std::uint32_t crc32(std::uint32_t crc, std::string_view bytes);

// A CSV file that rows are appended to: each row written and flushed with its errors checked,
// and a running CRC-32 of the whole file (kept in the checkpoint, so the prefix a checkpoint
// covers can be verified).
class AppendFile {
 public:
  // Opens `path` for appending; the existing content is read once for the CRC.
  void open(const std::string& path, std::string_view site);
  bool is_open() const { return fd_ >= 0; }
  void append(std::string_view text);  // throws WriteError
  std::uint64_t size() const { return size_; }
  std::uint32_t crc() const { return crc_; }
  void close();
  ~AppendFile() { close(); }

 private:
  int fd_ = -1;
  std::string path_, site_;
  std::uint64_t size_ = 0;
  std::uint32_t crc_ = 0;
};

// CRC-32 of the first `bytes` bytes of a file (throws IoError if it is shorter).
std::uint32_t crc32_of_prefix(const std::string& path, std::uint64_t bytes);
// Throws IoError ("PATH: damaged: ...") unless the first `bytes` bytes of the file have the CRC-32
// `want` that `recorded_by` (e.g. the checkpoint) recorded.
void verify_prefix(const std::string& path, std::uint64_t bytes, std::uint32_t want,
                   const std::string& recorded_by);

// Thrown when another process holds a run directory's lock (exit code 2: nothing was changed).
struct DirBusy : IoError {
  using IoError::IoError;
};

// An exclusive lock on a directory for as long as this object lives: flock(2) on DIR/run.lock,
// which holds the owner's pid and command line. Two engines appending to one run's records
// interleave their rows (a workflow restarted while its old job still ran did that once), so a
// run, a resume and a seal take it before they read or write anything of the directory's. The
// kernel drops the lock when the process ends however it ends, so it can never be stale; the
// file itself stays and means nothing without the lock.
class DirLock {
 public:
  DirLock() = default;
  // Takes the lock (the directory must exist). Throws DirBusy naming the holder if another
  // process has it, IoError if the lock file cannot be made.
  explicit DirLock(const std::string& dir);
  DirLock(DirLock&& o) noexcept : fd_(o.fd_) { o.fd_ = -1; }
  DirLock& operator=(DirLock&& o) noexcept;
  DirLock(const DirLock&) = delete;
  DirLock& operator=(const DirLock&) = delete;
  ~DirLock();
  bool held() const { return fd_ >= 0; }

 private:
  int fd_ = -1;
};

}  // namespace hf::durable
