#pragma once
// The files a mesh names beside itself: an OBJ's MTL libraries, an MTL's
// textures, a glTF's buffers and images. Read as they are named, or confined
// under one folder (ReadOptions::sideFilesUnder, `svodag build
// --side-files-under`), so that a mesh from elsewhere (an upload to
// svodag-serve) can name no other file of the machine. Every reader that
// opens a side file resolves it here. Internal to formats/mesh.
#include <string>
#include <string_view>

namespace svodag {

// The path of the side file `name` that a mesh names at `place` ("head.mtl:7:
// map_Kd", "scene.gltf: image 2"), relative to `folder` (that of the file
// naming it). With `under` empty, anywhere: an absolute name as it is, a
// relative one under `folder`, nothing checked. Otherwise throws
// Error(Input) "PLACE: side file NAME: WHY" when the name is absolute, has a
// `..` component, resolves (symlinks followed) outside `under`, or is not a
// regular file. A name that does not exist (nor does its link's target) is
// returned as resolved: each reader says what a missing side file means.
std::string resolveSideFile(std::string_view name, const std::string& folder,
                            const std::string& under, const std::string& place);

// True when `path` exists, resolves (symlinks followed) to a regular file
// under `under`: the check resolveSideFile makes, for a library (tinygltf)
// that looks for files itself.
bool isSideFileUnder(const std::string& path, const std::string& under);

// Opens the side file at `path` (as resolveSideFile returned it, maybe
// scans ago) for reading and checks what was opened, not the name: a
// regular file (a FIFO swapped in is refused, never waited on) and, with
// `under` non-empty, one whose real path lies under `under` (a symlink
// swapped in since the check is refused). Returns the descriptor, the
// caller's to close; throws Error(Input) "PLACE: side file PATH: WHY". For
// the readers that open a side file after the scan (pipeline's textures).
int openSideFile(const std::string& path, const std::string& under, const std::string& place);

}  // namespace svodag
