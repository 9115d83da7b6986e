// files that appear whole or not at all: write to a temporary name, fsync, rename.
#pragma once
#include <stdexcept>
#include <string>
#include <string_view>

namespace mcil {

struct IoError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// writes `bytes` to `path` atomically (tmp file in the same directory + fsync + rename).
// creates parent directories. throws IoError naming the path.
void write_file_atomic(const std::string& path, std::string_view bytes);

// fsyncs the directory that holds `path`, so that a rename into it survives a power cut
// (best effort: a directory that cannot be opened is left as it is).
void sync_parent_dir(const std::string& path);

// reads a whole file; throws IoError naming the path.
std::string read_file(const std::string& path);

// true if the path names a temporary file left by an interrupted write_file_atomic.
bool is_temp_file(std::string_view path);

}  // namespace mcil
