#include "io/durable.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>

namespace hf::durable {

namespace {

std::string reason(int err) {
  return std::strerror(err);
}

// The parsed HOPPERFLOW_TEST_FAIL_WRITE: site -> which write fails; counters per site.
struct Faults {
  std::map<std::string, long, std::less<>> fail_at;
  std::map<std::string, long, std::less<>> count;
  Faults() {
    const char* v = std::getenv("HOPPERFLOW_TEST_FAIL_WRITE");
    if (!v) return;
    std::string s(v);
    std::size_t p = 0;
    while (p < s.size()) {
      std::size_t e = s.find(',', p);
      if (e == std::string::npos) e = s.size();
      const std::string item = s.substr(p, e - p);
      const std::size_t c = item.find(':');
      if (c != std::string::npos) fail_at[item.substr(0, c)] = std::atol(item.c_str() + c + 1);
      p = e + 1;
    }
  }
};

Faults& faults() {
  static Faults f;
  return f;
}
std::mutex g_fault_mutex;

// write(2) of all bytes, retrying short writes and EINTR; an injected fault writes half and
// fails with ENOSPC. Returns 0 or the errno.
int write_all(int fd, std::string_view bytes, std::string_view site) {
  std::size_t limit = bytes.size();
  const bool fault = injected_fault(site);
  if (fault) limit = bytes.size() / 2;
  std::size_t done = 0;
  while (done < limit) {
    const ssize_t n = ::write(fd, bytes.data() + done, limit - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    done += static_cast<std::size_t>(n);
  }
  return fault ? ENOSPC : 0;
}

void fsync_dir(const std::string& path) {
  const auto dir = std::filesystem::path(path).parent_path();
  const int dfd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd < 0) throw WriteError("cannot open the directory of " + path + ": " + reason(errno));
  const int rc = ::fsync(dfd), err = errno;
  ::close(dfd);
  // Some file systems cannot fsync a directory (EINVAL); the rename is then as durable as they
  // make it.
  if (rc != 0 && err != EINVAL)
    throw WriteError("cannot fsync the directory of " + path + ": " + reason(err));
}

constexpr char kMagic[8] = {'H', 'F', 'D', 'I', 'G', 'E', 'S', 'T'};
constexpr unsigned char kHdf5Signature[8] = {0x89, 'H', 'D', 'F', '\r', '\n', 0x1a, '\n'};

void put_u64(char* p, std::uint64_t v) {
  for (int k = 0; k < 8; ++k) p[k] = static_cast<char>((v >> (8 * k)) & 0xff);
}
std::uint64_t get_u64(const char* p) {
  std::uint64_t v = 0;
  for (int k = 0; k < 8; ++k) v |= std::uint64_t(static_cast<unsigned char>(p[k])) << (8 * k);
  return v;
}

}  // namespace

bool injected_fault(std::string_view site) {
  Faults& f = faults();
  if (f.fail_at.empty()) return false;
  std::lock_guard<std::mutex> lock(g_fault_mutex);
  bool fail = false;
  for (std::string_view s : {site, std::string_view("any")}) {
    auto it = f.fail_at.find(s);
    if (it == f.fail_at.end()) continue;
    long& c = f.count[std::string(s)];
    if (++c == it->second) fail = true;
  }
  return fail;
}

std::uint32_t crc32(std::uint32_t crc, std::string_view bytes) {
  return static_cast<std::uint32_t>(
      ::crc32_z(crc, reinterpret_cast<const Bytef*>(bytes.data()), bytes.size()));
}

void write_file(const std::string& path, std::string_view bytes, std::string_view site,
                const std::string& keep_previous) {
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw WriteError("cannot create " + tmp + ": " + reason(errno));
  int err = write_all(fd, bytes, site);
  const char* what = "write";
  if (err == 0 && ::fsync(fd) != 0) err = errno, what = "fsync";
  if (::close(fd) != 0 && err == 0) err = errno, what = "close";
  if (err == 0 && !keep_previous.empty() && std::filesystem::exists(path)) {
    const std::string link_tmp = keep_previous + ".tmp";
    ::unlink(link_tmp.c_str());
    if (::link(path.c_str(), link_tmp.c_str()) == 0) {
      if (std::rename(link_tmp.c_str(), keep_previous.c_str()) != 0) {
        err = errno, what = "keep";
        ::unlink(link_tmp.c_str());
      }
    } else if (std::rename(path.c_str(), keep_previous.c_str()) != 0) {  // no hard links here
      err = errno, what = "keep";
    }
  }
  if (err == 0 && std::rename(tmp.c_str(), path.c_str()) != 0) err = errno, what = "rename";
  if (err != 0) {
    ::unlink(tmp.c_str());
    const std::string w(what);
    const std::string target = w == "rename" ? tmp + " to " + path
                               : w == "keep" ? path + " as " + keep_previous
                                             : tmp;
    throw WriteError("cannot " + w + " " + target + ": " + reason(err));
  }
  fsync_dir(path);
}

std::string read_file(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw IoError("cannot open " + path + ": " + reason(errno));
  std::string out;
  struct stat st {};
  if (::fstat(fd, &st) == 0 && st.st_size > 0) out.reserve(static_cast<std::size_t>(st.st_size));
  char buf[1 << 16];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      throw IoError("cannot read " + path + ": " + reason(err));
    }
    if (n == 0) break;
    out.append(buf, static_cast<std::size_t>(n));
  }
  ::close(fd);
  return out;
}

void seal(std::string& image) {
  if (image.size() <= kUserBlock) throw IoError("HDF5 image too small for its digest");
  std::memset(image.data(), 0, kUserBlock);
  std::memcpy(image.data(), kMagic, 8);
  put_u64(image.data() + 8, image.size());
  const std::uint32_t c = crc32(0, std::string_view(image).substr(kUserBlock));
  put_u64(image.data() + 16, c);
}

void verify(std::string_view b) {
  if (b.size() >= 8 && std::memcmp(b.data(), kHdf5Signature, 8) == 0)
    throw IoError(
        "unverifiable: a plain HDF5 file without hopperflow's digest block (written by "
        "another program, or by a hopperflow from before digests existed), so damage "
        "in it could not be detected (a run's files from before digests: hopperflow seal "
        "RUN_DIR)");
  if (b.size() <= kUserBlock || std::memcmp(b.data(), kMagic, 8) != 0)
    throw IoError("damaged: no hopperflow digest at the start of the file (" +
                  std::to_string(b.size()) + " bytes; truncated or overwritten?)");
  const std::uint64_t len = get_u64(b.data() + 8);
  if (len != b.size())
    throw IoError("damaged: the file has " + std::to_string(b.size()) + " bytes, its digest says " +
                  std::to_string(len) + " (truncated?)");
  for (std::size_t k = 24; k < kUserBlock; ++k)
    if (b[k] != 0) throw IoError("damaged: byte " + std::to_string(k) + " of the digest block");
  const std::uint64_t want = get_u64(b.data() + 16);
  const std::uint32_t got = crc32(0, b.substr(kUserBlock));
  if (want != got) {
    char m[96];
    std::snprintf(m, sizeof m, "damaged: CRC-32 %08x of the content, the digest says %08llx", got,
                  static_cast<unsigned long long>(want));
    throw IoError(m);
  }
}

void AppendFile::open(const std::string& path, std::string_view site) {
  close();
  path_ = path;
  site_ = std::string(site);
  const std::string existing = std::filesystem::exists(path) ? read_file(path) : std::string();
  size_ = existing.size();
  crc_ = crc32(0, existing);
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) throw WriteError("cannot open " + path + " for appending: " + reason(errno));
}

void AppendFile::append(std::string_view text) {
  const int err = write_all(fd_, text, site_);
  if (err != 0) {
    // Cut a partly written row off again, so the file stays a prefix of the true record.
    if (::ftruncate(fd_, static_cast<off_t>(size_)) != 0) {
    }
    throw WriteError("cannot append to " + path_ + ": " + reason(err));
  }
  size_ += text.size();
  crc_ = crc32(crc_, text);
}

void AppendFile::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

std::uint32_t crc32_of_prefix(const std::string& path, std::uint64_t bytes) {
  const std::string all = read_file(path);
  if (all.size() < bytes)
    throw IoError(path + " has " + std::to_string(all.size()) + " bytes, fewer than the " +
                  std::to_string(bytes) + " its checkpoint covers");
  return crc32(0, std::string_view(all).substr(0, bytes));
}

void verify_prefix(const std::string& path, std::uint64_t bytes, std::uint32_t want,
                   const std::string& recorded_by) {
  if (crc32_of_prefix(path, bytes) != want)
    throw IoError(path + ": damaged: its first " + std::to_string(bytes) +
                  " bytes differ from what " + recorded_by +
                  " recorded (CRC-32); 'hopperflow check' lists the damage");
}

namespace {

// "pid N: ARGV..." of this process, for whoever finds the directory locked.
std::string lock_owner_text() {
  std::string cmd;
  try {
    cmd = read_file("/proc/self/cmdline");
  } catch (const IoError&) {
  }
  for (char& c : cmd)
    if (c == '\0') c = ' ';
  while (!cmd.empty() && cmd.back() == ' ') cmd.pop_back();
  return "pid " + std::to_string(::getpid()) + (cmd.empty() ? "" : ": " + cmd) + "\n";
}

}  // namespace

DirLock::DirLock(const std::string& dir) {
  const std::string path = (std::filesystem::path(dir) / "run.lock").string();
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) throw IoError("cannot open " + path + " to lock the run directory: " + reason(errno));
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    std::string holder;
    if (err == EWOULDBLOCK) {
      try {
        holder = read_file(path);
      } catch (const IoError&) {
      }
      while (!holder.empty() && holder.back() == '\n') holder.pop_back();
    }
    ::close(fd);
    if (err != EWOULDBLOCK) throw IoError("cannot lock " + path + ": " + reason(err));
    throw DirBusy(dir + " is in use by another hopperflow (" +
                  (holder.empty() ? std::string("its pid not yet written") : holder) +
                  "); nothing was changed. Wait for it to end, or stop it with kill -TERM "
                  "(it writes a checkpoint) and resume");
  }
  // Who holds it, for the message above; the lock works without it, so a failure is ignored.
  const std::string owner = lock_owner_text();
  if (::ftruncate(fd, 0) == 0) {
    [[maybe_unused]] const ssize_t n = ::pwrite(fd, owner.data(), owner.size(), 0);
  }
  fd_ = fd;
}

DirLock& DirLock::operator=(DirLock&& o) noexcept {
  if (this != &o) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = o.fd_;
    o.fd_ = -1;
  }
  return *this;
}

DirLock::~DirLock() {
  if (fd_ >= 0) ::close(fd_);  // closing the last descriptor releases the flock
}

}  // namespace hf::durable
