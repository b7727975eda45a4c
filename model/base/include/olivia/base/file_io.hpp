// Whole-file reads and durable writes. Every failure throws IoError (kind kIo) carrying
// the errno, with a message "<what> <path>: <strerror>" ("cannot write
// /data/blobs/ab/ab12….tmp-41-3: No space left on device"); the store maps ENOSPC and
// EDQUOT to its StorageFullError.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

namespace olivia {

// Replaces `path` with `bytes` atomically and durably: written to a temporary file beside
// it (same directory, named after the file, the process id and a counter, so concurrent
// writers never share one), fsynced, renamed over `path`, then the directory fsynced.
// Readers see the old content or the new, never a part. On failure the temporary file is
// removed (on a full disk it holds the space others need) and `path` is untouched.
void write_file_atomic(const std::filesystem::path& path, std::string_view bytes);

// Creates or truncates `path`, writes `bytes` in place and fsyncs it: for files inside a
// temporary directory that is renamed into place as a whole (a model version), where a
// rename per file would add nothing. A failure may leave the file partly written.
void write_file_synced(const std::filesystem::path& path, std::string_view bytes);

// fsyncs a file that is already written (throws IoError when it cannot be opened or synced).
void fsync_file(const std::filesystem::path& path);

// fsyncs a directory after renames into it, so the new names survive a power cut. Best
// effort, never throws: some file systems refuse fsync on a directory (EINVAL), and the
// data itself is already synced; an empty path means the current directory.
void fsync_directory(const std::filesystem::path& dir);

// The whole file as bytes; throws IoError when it cannot be opened or read.
std::string read_file(const std::filesystem::path& path);

}  // namespace olivia
