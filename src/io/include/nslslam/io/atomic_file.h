#pragma once
// Output files that are all or nothing: every writer of module io (PLY, PNG, PFM, trajectories,
// timestamps, sequence.yaml) and the application's JSON files write through AtomicFile, so a
// failed write (an exception, a full disk, a file-size limit, a killed process) never leaves a
// truncated file under the final name, and an older file of that name stays as it was until the
// new one is complete.
//
// The temporary is a hidden sibling of the final file, ".<name>.tmp-<pid>": in the same
// directory, so that the rename is atomic, and named so that no frame pattern (NNNNNN.png) and no
// extension check takes it for an output. A killed process can leave one behind; RemoveOutputs
// removes those of the names it owns.
//
// The file is renamed without fsync: the guarantee covers failures of the process and of its
// writes, not a power loss.

#include <cstddef>
#include <functional>
#include <string>
#include <string_view>

namespace nsl::io {

class AtomicFile {
 public:
  // Creates the temporary beside `path`. Throws nsl::Error naming `path` when it cannot (no such
  // directory, no permission). Two writers of the same path at once in one process are a bug of
  // the caller: they share the temporary.
  explicit AtomicFile(std::string path);
  // Without Commit (an exception on the way): removes the temporary; the final name is untouched.
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  // Appends bytes. Throws nsl::Error naming `path` and the reason ("No space left on device").
  void Write(const void* data, size_t bytes);
  void Write(std::string_view text) { Write(text.data(), text.size()); }
  // Closes the temporary and renames it to `path`, replacing an older file. Throws nsl::Error
  // naming `path` when closing or renaming fails (the temporary is then removed).
  void Commit();

  const std::string& path() const { return path_; }

 private:
  std::string path_, temporary_;
  int fd_ = -1;  // the open temporary; -1 once closed
};

// Writes `contents` to `path` through an AtomicFile.
void WriteFileAtomically(const std::string& path, std::string_view contents);

// The temporary name AtomicFile uses for `path` in this process.
std::string TemporaryPathFor(const std::string& path);

// Removes the files directly in `dir` whose name `owned` accepts, and the temporaries that an
// AtomicFile of any process left for such names; never anything else (a user's files stay).
// What a command calls before it writes into an existing folder, so that no file of an earlier
// run poses as one of the new run. Returns how many files it removed; a missing `dir` holds
// none. Throws nsl::Error naming the file that could not be removed.
int RemoveOutputs(const std::string& dir, const std::function<bool(const std::string&)>& owned);

}  // namespace nsl::io
