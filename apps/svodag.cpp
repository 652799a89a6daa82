// The svodag command line: parses, calls the library, maps errors to exit
// codes (docs/cli.md). Nothing here knows how a stage works.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "core/dag.h"
#include "core/error.h"
#include "formats/mesh/mesh.h"
#include "formats/stats.h"
#include "formats/svdag.h"
#include "formats/vdb.h"
#include "pipeline/build.h"

using namespace svodag;

namespace {

void refuseToReplace(const std::string& path, bool force) {
  if (!force && std::filesystem::exists(path))
    throw Error(ErrorKind::Usage, path + ": exists already; give --force to replace it");
}

int runInfo(const std::string& path) {
  const SvdagFile file = SvdagFile::open(path);
  const SvdagContents& c = file.contents();
  std::printf("file        %s\n", path.c_str());
  std::printf("bytes       %llu\n", static_cast<unsigned long long>(c.fileBytes));
  std::printf("format      .svdag version 1\n");
  std::printf("depth       %d (%llu^3 voxels)\n", c.dag.depth, static_cast<unsigned long long>(uint64_t{1} << c.dag.depth));
  std::printf("origin      %.17g %.17g %.17g\n", c.transform.origin[0], c.transform.origin[1], c.transform.origin[2]);
  std::printf("voxel size  %.17g\n", c.transform.voxelSize);
  std::printf("voxels      %llu\n", static_cast<unsigned long long>(c.voxelCount));
  const auto nodes = dagNodesPerLevel(c.dag);
  uint64_t total = 0;
  for (size_t l = 0; l < nodes.size(); ++l) {
    std::printf("level %2zu    %12llu nodes  checksum %016llx%s\n", l, static_cast<unsigned long long>(nodes[l]),
                static_cast<unsigned long long>(c.levelChecksums[l]), l + 1 == nodes.size() ? "  (4^3 leaf bricks)" : "");
    total += nodes[l];
  }
  std::printf("nodes       %llu\n", static_cast<unsigned long long>(total));
  std::printf("metadata    %s\n", c.metadataJson.c_str());
  return 0;
}

int runVerify(const std::string& path) {
  const SvdagFile file = SvdagFile::open(path);  // structure, checksums, references
  const std::string fault = findMinimalityFault(file.contents().dag);
  if (!fault.empty()) throw Error(ErrorKind::Format, path + ": not a minimal canonical DAG: " + fault);
  std::printf("%s: valid (%llu voxels, minimal DAG)\n", path.c_str(), static_cast<unsigned long long>(file.contents().voxelCount));
  return 0;
}

int runStats(const std::string& path, bool json) {
  const SvdagFile file = SvdagFile::open(path);
  const DagStats stats = computeStats(file.contents(), std::filesystem::temp_directory_path().string());
  std::cout << (json ? statsJson(stats) + "\n" : statsTable(stats));
  return 0;
}

int runExportVdb(const std::string& in, const std::string& out, bool force) {
  refuseToReplace(out, force);
  const SvdagFile file = SvdagFile::open(in);
  checkDecodableInMemory(file.contents().dag, in, 16 + 64);  // bricks, and OpenVDB's leaf nodes
  exportVdb(decodeDag(file.contents().dag), file.contents().transform, out);
  return 0;
}

int runImportVdb(const std::string& in, const std::string& out, const std::string& gridName, bool force) {
  refuseToReplace(out, force);
  const uint64_t voxels = importVdbToSvdag(in, out, gridName);
  std::fprintf(stderr, "%s: %llu voxels from %s\n", out.c_str(), static_cast<unsigned long long>(voxels), in.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"svodag: triangle meshes to sparse voxel DAGs"};
  app.require_subcommand(1);
  app.set_version_flag("--version", SVODAG_VERSION);

  BuildOptions build;
  bool force = false;
  auto* buildCmd = app.add_subcommand("build", "voxelize meshes into one .svdag file");
  buildCmd->add_option("inputs", build.inputs, "meshes (.ply, .obj, .stl, .off, .drc); several build their union")->required();
  buildCmd->add_option("-o,--output", build.output, "the .svdag file to write")->required();
  auto* depthOpt = buildCmd->add_option("-d,--depth", build.depth, "grid of 2^N voxels per axis")->check(CLI::Range(3, 21));
  buildCmd->add_option("-s,--voxel-size", build.voxelSize, "voxel edge in world units (instead of --depth)")->excludes(depthOpt);
  buildCmd->add_option("-m,--mode", build.mode, "conservative (default), thin, sample or exact (docs/robustness.md)");
  buildCmd->add_option("--fill", build.fill, "surface (default) or solid: the voxels whose centre is inside the closed mesh");
  buildCmd->add_flag("--skip-bad", build.skipBad, "drop triangles with bad indices or NaN vertices and report how many");
  buildCmd->add_option("-t,--threads", build.threads, "worker threads (default: one per core); the output does not depend on it");
  buildCmd->add_flag("-f,--force", force, "replace the output if it exists");

  std::string path;
  auto* infoCmd = app.add_subcommand("info", "header, depth and nodes per level of a .svdag file");
  infoCmd->add_option("file", path)->required();
  auto* verifyCmd = app.add_subcommand("verify", "validate a .svdag file completely, minimality included");
  verifyCmd->add_option("file", path)->required();
  bool json = false;
  auto* statsCmd = app.add_subcommand("stats", "sizes of the seed's encodings and OpenVDB on the file's voxels");
  statsCmd->add_option("file", path)->required();
  statsCmd->add_flag("--json", json, "one JSON object instead of tables");

  std::string in, out, gridName;
  bool vdb = false;
  auto* exportCmd = app.add_subcommand("export", "write the voxels in another format");
  exportCmd->add_flag("--vdb", vdb, "as an OpenVDB MaskGrid")->required();
  exportCmd->add_option("input", in, "the .svdag file")->required();
  exportCmd->add_option("output", out, "the .vdb file")->required();
  exportCmd->add_flag("-f,--force", force, "replace the output if it exists");
  auto* importCmd = app.add_subcommand("import", "make a .svdag file from another format");
  importCmd->add_flag("--vdb", vdb, "from an OpenVDB grid's active voxels")->required();
  importCmd->add_option("input", in, "the .vdb file")->required();
  importCmd->add_option("-o,--output", out, "the .svdag file")->required();
  importCmd->add_option("--grid", gridName, "the grid to take (default: the first)");
  importCmd->add_flag("-f,--force", force, "replace the output if it exists");
  auto* convertCmd = app.add_subcommand("convert", "rewrite a mesh as binary little-endian PLY");
  convertCmd->add_option("input", in, "the mesh")->required();
  convertCmd->add_option("-o,--output", out, "the .ply file")->required();
  convertCmd->add_flag("-f,--force", force, "replace the output if it exists");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : static_cast<int>(ErrorKind::Usage);
  }

  try {
    if (*buildCmd) {
      refuseToReplace(build.output, force);
      const BuildReport r = buildInMemory(build);
      if (r.skippedTriangles > 0)
        std::fprintf(stderr, "%s: skipped %llu bad triangles (--skip-bad)\n", build.output.c_str(), static_cast<unsigned long long>(r.skippedTriangles));
      std::fprintf(stderr,
                   "%s: %llu triangles -> %llu voxels at depth %d (%s, %s; %llu of %llu candidate pairs decided exactly), "
                   "%llu SVO nodes -> %llu DAG nodes, %llu bytes, %.2f s\n",
                   build.output.c_str(), static_cast<unsigned long long>(r.triangles), static_cast<unsigned long long>(r.voxels),
                   r.depth, build.mode.c_str(), build.fill.c_str(), static_cast<unsigned long long>(r.exactTests),
                   static_cast<unsigned long long>(r.candidatePairs), static_cast<unsigned long long>(r.svoNodes),
                   static_cast<unsigned long long>(r.dagNodes), static_cast<unsigned long long>(r.fileBytes), r.seconds);
      return 0;
    }
    if (*infoCmd) return runInfo(path);
    if (*verifyCmd) return runVerify(path);
    if (*statsCmd) return runStats(path, json);
    if (*exportCmd) return runExportVdb(in, out, force);
    if (*importCmd) return runImportVdb(in, out, gridName, force);
    if (*convertCmd) {
      refuseToReplace(out, force);
      writeBinaryPly(readMesh(in), out);
      return 0;
    }
  } catch (const Error& e) {
    std::fprintf(stderr, "svodag: error: %s\n", e.what());
    return static_cast<int>(e.kind());
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "svodag: error: out of memory\n");
    return static_cast<int>(ErrorKind::Io);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "svodag: internal error: %s\n", e.what());
    return static_cast<int>(ErrorKind::Internal);
  }
  return 0;
}
