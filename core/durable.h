#pragma once
// Durability against a power cut or an OS crash: fsync. A rename is atomic but, until
// the data and the folder are on disk, a power cut can leave the new name pointing at an
// empty or half file, or lose the rename. The order that survives one:
//
//   write "<name>.tmp-..." ─► SyncFile ─► rename ─► SyncDirectory(parent)   (WriteFileAtomically)
//   fill "<folder>.partial/" ─► RenameDurably(partial, folder)              (a finished folder)
//   ... and only then the catalogue row that points at it.
//
// Errors are InputErrors naming the path and the system's reason.
#include <filesystem>

namespace hs {

// The file's contents and size reach the disk (fsync).
void SyncFile(const std::filesystem::path& file);
// The folder's entries (files created, renamed or removed in it) reach the disk.
void SyncDirectory(const std::filesystem::path& dir);
// Every regular file and folder under `root` (a file or a folder), then `root` itself.
// Symbolic links are not followed.
void SyncTree(const std::filesystem::path& root);
// SyncTree(from), rename `from` to `to` (which must not be a non-empty folder), then
// SyncDirectory of the folder(s) holding both names.
void RenameDurably(const std::filesystem::path& from, const std::filesystem::path& to);

}  // namespace hs
