#pragma once
// The work directory of one build: what it is (the manifest), what is done
// (the journal), and the artifacts in between (triangle bins, tile DAGs,
// merged levels). Every artifact is written to a temporary name, flushed and
// renamed before the journal names it, so an entry in the journal means a
// whole file on disk; a rerun checks each file against its journal checksum.
#include <cstdint>
#include <mutex>
#include <string>
#include <vector>

#include "formats/file_io.h"  // hex64, parseHex64

namespace svodag {

// An advisory lock on a file (flock), held for the object's life: a second
// holder that would conflict is refused at once with `busy` (Error Usage).
class FileLock {
 public:
  enum class Mode { Exclusive, Shared };
  FileLock(const std::string& path, Mode mode, const std::string& busy);
  ~FileLock();
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;

 private:
  int fd_ = -1;
};

// Where each file of a work directory lives; the one owner of those names.
// It touches nothing: a step may ask for a path before it takes the lock.
class WorkLayout {
 public:
  explicit WorkLayout(std::string root) : root_(std::move(root)) {}

  const std::string& root() const { return root_; }
  std::string manifest() const { return root_ + "/manifest.json"; }
  std::string journal() const { return root_ + "/journal"; }
  std::string plan() const { return root_ + "/plan.json"; }  // svodag plan's list of tile jobs
  std::string lock() const { return root_ + "/lock"; }
  // The journal of one tile shard: shards append to their own files.
  std::string shardJournal(int shard, int shards) const;
  std::string shardLock(int shard, int shards) const {
    return shardJournal(shard, shards) + ".lock";
  }
  std::vector<std::string> shardJournals() const;  // every shard journal there is
  std::string binsFolder() const { return root_ + "/bins"; }
  std::string tilesFolder() const { return root_ + "/tiles"; }
  std::string levelsFolder() const { return root_ + "/levels"; }
  std::vector<std::string> folders() const {
    return {root_, binsFolder(), tilesFolder(), levelsFolder()};
  }  // the root first
  std::string bins() const { return binsFolder() + "/triangles.bin"; }
  std::string tile(uint64_t index) const;
  std::string level(int globalLevel) const;
  // A coloured build (docs/colour.md): the textures its bins' colours index
  // (their list, and the texels a reader decoded itself), each tile's cell
  // colours, and each merged level's colours (0 = root .. depth = voxels).
  std::string textures() const { return binsFolder() + "/textures.json"; }
  std::string decodedTexture(size_t index) const;
  std::string tileColours(uint64_t index) const;
  std::string colourLevel(int globalLevel) const;
  std::string scratch(const std::string& name) const {
    return levelsFolder() + "/" + name + ".scratch";
  }

 private:
  std::string levelFile(int globalLevel, const char* extension) const;
  std::string root_;
};

class WorkDir : public WorkLayout {
 public:
  // Creates the directory and its folders, and locks it: a second build in
  // the same directory at the same time is refused (Error Usage). Tile
  // shards (svodag tile) share the lock with each other; a build, a plan
  // or a merge holds it alone.
  enum class Lock { Exclusive, Shared };
  explicit WorkDir(std::string root, Lock lock = Lock::Exclusive);

  // The first entry svodag would not have made here ("" when none): a
  // directory without a manifest is cleared only when it holds nothing else,
  // so that --work naming a folder of the user's deletes none of its files.
  std::string foreignEntry() const;

  // Removes the bins, tiles and merged levels; the manifest and journal stay.
  void removeArtifacts() const;
  // Empties levels/ but for the colour levels: merged levels and scratch
  // files are never reused; a colour level is when its journal record says so.
  void clearLevels() const;

 private:
  static std::string created(std::string root);  // the root, once its folders exist
  FileLock lock_;
};

// Append-only record of finished steps, one line each: space-separated
// fields, then the XXH3-64 of the text before it. A line that does not check
// out (torn by a crash mid-write) ends the journal: it and anything after it
// are ignored, and the next append starts over from there.
class Journal {
 public:
  // Without `repair` a torn tail is only ignored, not cut: for reading the
  // journal of another process that may still be appending to it.
  explicit Journal(std::string path, bool repair = true);

  const std::vector<std::vector<std::string>>& entries() const { return entries_; }
  void append(const std::vector<std::string>& fields);  // thread-safe
  void clear();

 private:
  std::string path_;
  std::vector<std::vector<std::string>> entries_;
  std::mutex lock_;
};

// Doubles that survive the round trip exactly (hexadecimal floating point).
std::string exactDouble(double value);
double parseExactDouble(const std::string& text, const std::string& what);

// The differences between two manifests (JSON objects), one per line such as
// "parameters.depth: 12 before, 13 now"; empty when they are equal.
std::string manifestDifferences(const std::string& before, const std::string& now);

}  // namespace svodag
