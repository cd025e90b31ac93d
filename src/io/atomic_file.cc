#include "nslslam/io/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <system_error>
#include <vector>

#include "nslslam/core/error.h"

namespace fs = std::filesystem;

namespace nsl::io {
namespace {

constexpr std::string_view kTemporaryTag = ".tmp-";

std::string Reason(int err) { return std::system_category().message(err); }

// The final name a temporary stands for, or "" when `name` is not one of AtomicFile's.
std::string FinalNameOf(const std::string& name) {
  const size_t tag = name.rfind(kTemporaryTag);
  if (name.size() < 2 || name[0] != '.' || tag == std::string::npos || tag < 2) return "";
  const std::string pid = name.substr(tag + kTemporaryTag.size());
  if (pid.empty() || pid.find_first_not_of("0123456789") != std::string::npos) return "";
  return name.substr(1, tag - 1);
}

}  // namespace

std::string TemporaryPathFor(const std::string& path) {
  const fs::path p(path);
  const std::string hidden =
      "." + p.filename().string() + std::string(kTemporaryTag) + std::to_string(::getpid());
  return (p.parent_path() / hidden).string();
}

AtomicFile::AtomicFile(std::string path)
    : path_(std::move(path)), temporary_(TemporaryPathFor(path_)) {
  Require(!fs::path(path_).filename().empty(), path_, ": cannot write (not a file name)");
  // O_TRUNC rather than O_EXCL: a temporary of this name is the remains of a killed process that
  // had this process id, never a file in use.
  do {
    fd_ = ::open(temporary_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  } while (fd_ < 0 && errno == EINTR);
  if (fd_ < 0) Fail(path_, ": cannot open for writing (", Reason(errno), ")");
}

AtomicFile::~AtomicFile() {
  if (fd_ >= 0) ::close(fd_);
  if (!temporary_.empty()) ::unlink(temporary_.c_str());
}

void AtomicFile::Write(const void* data, size_t bytes) {
  Require(fd_ >= 0, path_, ": write after commit");
  const char* p = static_cast<const char*>(data);
  while (bytes > 0) {
    const ssize_t n = ::write(fd_, p, bytes);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) Fail(path_, ": write failed (", n < 0 ? Reason(errno) : "no progress", ")");
    p += n;
    bytes -= static_cast<size_t>(n);
  }
}

void AtomicFile::Commit() {
  Require(fd_ >= 0, path_, ": committed twice");
  // close() reports the errors of writes that a network or quota-limited file system deferred;
  // it is not retried on EINTR, as the descriptor is released either way on Linux.
  const int closed = ::close(fd_);
  fd_ = -1;
  if (closed != 0) Fail(path_, ": write failed on close (", Reason(errno), ")");
  if (::rename(temporary_.c_str(), path_.c_str()) != 0)
    Fail(path_, ": cannot replace (", Reason(errno), ")");
  temporary_.clear();
}

void WriteFileAtomically(const std::string& path, std::string_view contents) {
  AtomicFile f(path);
  f.Write(contents);
  f.Commit();
}

int RemoveOutputs(const std::string& dir, const std::function<bool(const std::string&)>& owned) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return 0;
  std::vector<fs::path> doomed;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    if (!it->is_regular_file(ec) && !it->is_symlink(ec)) continue;
    const std::string name = it->path().filename().string();
    const std::string final_name = FinalNameOf(name);
    if (owned(name) || (!final_name.empty() && owned(final_name))) doomed.push_back(it->path());
  }
  Require(!ec, dir, ": cannot list the directory (", ec.message(), ")");
  for (const fs::path& p : doomed) {
    fs::remove(p, ec);
    Require(!ec, p.string(), ": cannot remove the file of an earlier run (", ec.message(), ")");
  }
  return static_cast<int>(doomed.size());
}

}  // namespace nsl::io
