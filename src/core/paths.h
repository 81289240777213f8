// Paths that come from data: a name a dataset gives (a LeRobot feature, an RLDS split) may only
// ever be one component of a path fpc makes, and a path a dataset gives (LeRobot's path
// templates) may only name something inside the dataset.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

namespace fpc {

// A single file or folder name: not empty, not "." or "..", at most 255 bytes, without '/', '\'
// or control characters (NUL among them).
bool is_path_component(std::string_view name);
// That rule as an error message says it.
inline constexpr const char* kPathComponentRule = "no '/', '\\', '..' or control characters, at most 255 bytes";

// A relative path that stays below where it starts: not absolute, not empty, no ".." component.
bool stays_inside(const std::filesystem::path& relative);

// `a` is `b` or lies under it, after both are made absolute and resolved as far as they exist
// (weakly_canonical: symlinks of the existing part followed).
bool is_within(const std::filesystem::path& a, const std::filesystem::path& b);

// Whether `path` exists as anything, a dangling symlink included (std::filesystem::exists
// follows a symlink and says no for a dangling one).
bool path_taken(const std::filesystem::path& path);

}  // namespace fpc
