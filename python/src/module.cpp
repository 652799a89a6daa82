// The svodag Python module's native part (svodag._svodag): a .svdag read
// level by level (level_reader.h) from a file or from ranges fetched by a
// Python function, its cells as numpy arrays, and rays through it on
// threads with the GIL released. The Python package (src/svodag) wraps it.
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <mutex>
#include <thread>

#include <sys/resource.h>
#include <unistd.h>

#include "cells.h"
#include "core/error.h"
#include "core/machine_memory.h"
#include "core/parallel.h"
#include "level_reader.h"
#include "render/compact_trace.h"
#include "render/trace.h"

namespace py = pybind11;

namespace svodag::python {

namespace {

// Ranges fetched by a Python function fetch(offset, length) -> bytes (an HTTP
// range request), kept for the life of the source. A range is fetched from
// the multiple of 8 at or below its offset, so that the sections in it are
// as aligned in memory as in the file.
class FetchedSource final : public ByteSource {
 public:
  FetchedSource(uint64_t size, py::function fetch, std::string name)
      : size_(size), fetch_(std::move(fetch)), name_(std::move(name)) {}
  ~FetchedSource() override {
    py::gil_scoped_acquire gil;
    fetch_ = py::function();
  }
  uint64_t size() const override { return size_; }
  std::span<const uint8_t> read(uint64_t offset, uint64_t length) override {
    const uint64_t start = offset / 8 * 8, count = offset + length - start;
    std::vector<uint64_t> chunk;
    {
      py::gil_scoped_acquire gil;
      const py::bytes got = fetch_(start, count);
      const std::string_view bytes = got;
      if (bytes.size() != count)
        throw Error(ErrorKind::Io, name_ + ": asked for " + std::to_string(count) +
                                       " bytes at byte " + std::to_string(start) + ", got " +
                                       std::to_string(bytes.size()));
      // Allocated once the bytes are here: a size the server claims costs nothing.
      chunk.resize((count + 7) / 8);
      std::memcpy(chunk.data(), bytes.data(), count);
    }
    chunks_.push_back(std::move(chunk));
    return {reinterpret_cast<const uint8_t*>(chunks_.back().data()) + (offset - start),
            size_t(length)};
  }

 private:
  uint64_t size_;
  py::function fetch_;
  std::string name_;
  std::vector<std::vector<uint64_t>> chunks_;
};

// (N, 3) float64 rows, or one row of 3 shared by every ray.
using Rows = py::array_t<double, py::array::c_style | py::array::forcecast>;
size_t rowCount(const Rows& rows, const char* what) {
  if (rows.ndim() == 1 && rows.shape(0) == 3) return 1;
  if (rows.ndim() != 2 || rows.shape(1) != 3)
    throw Error(ErrorKind::Usage, std::string(what) + ": want an (N, 3) array or one point of 3");
  return size_t(rows.shape(0));
}

// What this process may still allocate: the machine's memory or a cgroup's
// lower limit (core/machine_memory.h), or less under a ulimit on its
// address space (then bad_alloc would come first).
long double memoryLeft() {
  const long double pageSize = (long double)sysconf(_SC_PAGESIZE);
  long double memory = (long double)machineMemory().bytes;
  rlimit limit{};
  if (getrlimit(RLIMIT_AS, &limit) == 0 && limit.rlim_cur != RLIM_INFINITY) {
    long double mapped = 0;  // the address space in use, /proc/self/statm's first field
    if (std::FILE* statm = std::fopen("/proc/self/statm", "r")) {
      unsigned long long pages = 0;
      if (std::fscanf(statm, "%llu", &pages) == 1) mapped = (long double)pages * pageSize;
      std::fclose(statm);
    }
    memory = std::min(memory, std::max(0.0L, (long double)limit.rlim_cur - mapped));
  }
  return memory;
}

class NativeDag {
 public:
  explicit NativeDag(std::unique_ptr<LevelReader> reader) : reader_(std::move(reader)) {}

  static std::unique_ptr<NativeDag> openFile(const std::string& path) {
    py::gil_scoped_release release;
    return std::make_unique<NativeDag>(
        std::make_unique<LevelReader>(std::make_unique<MappedFileSource>(path), path));
  }
  static std::unique_ptr<NativeDag> openFetched(const std::string& name, uint64_t size,
                                                py::function fetch) {
    auto source = std::make_unique<FetchedSource>(size, std::move(fetch), name);
    py::gil_scoped_release release;
    return std::make_unique<NativeDag>(std::make_unique<LevelReader>(std::move(source), name));
  }

  const LevelReader& reader() const { return *reader_; }

  // A version-2 file's group size (level 0 holds it), 0 for version 1.
  int symmetryGroup() {
    if (!reader_->compact()) return 0;
    load(1);
    return reader_->symmetryGroup();
  }

  void load(int count) {
    py::gil_scoped_release release;
    std::lock_guard lock(mutex_);
    reader_->load(count);
  }

  int checkLevel(std::optional<int> level) const {
    const int l = level.value_or(reader_->depth());
    if (l < 1 || l > reader_->depth())
      throw Error(ErrorKind::Usage, reader_->name() + ": level " + std::to_string(l) +
                                        " outside [1, " + std::to_string(reader_->depth()) + "]");
    return l;
  }
  CellBox checkBox(int level, std::optional<std::array<std::array<int64_t, 3>, 2>> box) const {
    const int64_t n = int64_t{1} << level;
    CellBox b{{0, 0, 0}, {n, n, n}};
    if (box) {
      b.lo = (*box)[0], b.hi = (*box)[1];
      // Far beyond any grid (2^21), and hi - lo cannot overflow.
      constexpr int64_t kFar = int64_t{1} << 61;
      for (int a = 0; a < 3; ++a)
        b.lo[a] = std::clamp(b.lo[a], -kFar, kFar), b.hi[a] = std::clamp(b.hi[a], -kFar, kFar);
      for (int a = 0; a < 3; ++a)
        if (b.lo[a] > b.hi[a])
          throw Error(ErrorKind::Usage,
                      "box: the low corner is above the high corner on axis " + std::to_string(a));
    }
    return b;
  }

  py::array_t<int32_t> voxels(std::optional<int> levelArg,
                              std::optional<std::array<std::array<int64_t, 3>, 2>> boxArg) {
    const int level = checkLevel(levelArg);
    const CellBox box = checkBox(level, boxArg);
    load(levelsFor(level, reader_->depth()));
    auto* xyz = new std::vector<int32_t>();
    py::capsule owner(xyz, [](void* p) { delete static_cast<std::vector<int32_t>*>(p); });
    // Refused before listing: more rows than the machine's memory (a tiny
    // DAG can hold 2^63 voxels). Counted only where the cells could be that
    // many: no more than the box's, nor (all levels read and checked) the voxels.
    long double bound = 1;
    for (int a = 0; a < 3; ++a)
      bound *= (long double)std::max<int64_t>(
          0, std::min(box.hi[a], int64_t{1} << level) - std::max(box.lo[a], int64_t{0}));
    if (level >= reader_->depth() - 1) bound = std::min(bound, (long double)reader_->voxelCount());
    const long double memory = memoryLeft(), rowBytes = 3 * sizeof(int32_t);
    if (bound * rowBytes > memory) {
      py::gil_scoped_release release;
      const uint64_t cells = countCells(levels(), level, box, uint64_t(memory / rowBytes));
      if ((long double)cells * rowBytes > memory)
        throw Error(ErrorKind::Limit, reader_->name() + ": voxels: level " + std::to_string(level) +
                                          " holds more than " +
                                          std::to_string(uint64_t(memory / rowBytes)) +
                                          " cells there, more rows of 12 bytes than the machine's "
                                          "memory (" +
                                          std::to_string(uint64_t(memory)) + ")");
      xyz->reserve(3 * cells);
    } else if (level == reader_->depth() && !boxArg) {
      // Every voxel: their number is known, so the rows are written once, never moved.
      xyz->reserve(3 * reader_->voxelCount());
    }
    {
      py::gil_scoped_release release;
      appendCells(levels(), level, box, *xyz);
      reader_->throwIfChanged();
    }
    return py::array_t<int32_t>({py::ssize_t(xyz->size() / 3), py::ssize_t(3)}, xyz->data(), owner);
  }

  // The colours of the cells voxels(level) gives, in the same (Morton) order.
  py::array_t<uint8_t> colours(std::optional<int> levelArg) {
    const int level = checkLevel(levelArg);
    if (!reader_->hasColour())
      throw Error(ErrorKind::Usage, reader_->name() + ": the file has no colour");
    load(reader_->levelCount());  // the attribute is validated whole (LevelReader::colour)
    // Refused before allocating: a few bytes of colour can claim 2^30 cells
    // of one colour, each 3 bytes here.
    const uint64_t cells = colourAttribute().cellCount(level);
    const long double memory = memoryLeft();
    if ((long double)cells * sizeof(Srgb8) > memory)
      throw Error(ErrorKind::Limit, reader_->name() + ": colours: level " + std::to_string(level) +
                                        " holds " + std::to_string(cells) +
                                        " cells, more rows of 3 bytes than the memory left (" +
                                        std::to_string(uint64_t(memory)) + " bytes)");
    auto* rgb = new std::vector<Srgb8>();
    py::capsule owner(rgb, [](void* p) { delete static_cast<std::vector<Srgb8>*>(p); });
    {
      py::gil_scoped_release release;
      *rgb = colourAttribute().levelColours(level);
      reader_->throwIfChanged();
    }
    return py::array_t<uint8_t>({py::ssize_t(rgb->size()), py::ssize_t(3)},
                                reinterpret_cast<const uint8_t*>(rgb->data()), owner);
  }

  // The colour error bound E (0 lossless); a file without colour has none.
  std::optional<int> colourError() {
    if (!reader_->hasColour()) return std::nullopt;
    load(reader_->levelCount());
    py::gil_scoped_release release;
    return colourAttribute().maxError();
  }

  py::array_t<bool> dense(std::array<std::array<int64_t, 3>, 2> boxArg,
                          std::optional<int> levelArg) {
    const int level = checkLevel(levelArg);
    const CellBox box = checkBox(level, boxArg);
    // Refused before allocating: a box larger than the machine's memory.
    const long double count =
        (long double)(box.hi[0] - box.lo[0]) * (box.hi[1] - box.lo[1]) * (box.hi[2] - box.lo[2]);
    const long double memory = memoryLeft();
    if (count > memory)
      throw Error(ErrorKind::Limit, "dense: the box holds " +
                                        std::to_string(uint64_t(std::min(count, 1e19L))) +
                                        " cells, more bytes than the machine's memory (" +
                                        std::to_string(uint64_t(memory)) + ")");
    load(levelsFor(level, reader_->depth()));
    py::array_t<bool> out({box.hi[0] - box.lo[0], box.hi[1] - box.lo[1], box.hi[2] - box.lo[2]});
    auto* cells = reinterpret_cast<uint8_t*>(out.mutable_data());
    {
      py::gil_scoped_release release;
      std::memset(cells, 0, size_t(out.size()));
      markCells(levels(), level, box, cells);
      reader_->throwIfChanged();
    }
    return out;
  }

  py::array_t<bool> contains(const Rows& points, std::optional<int> levelArg) {
    const int level = checkLevel(levelArg);
    const size_t n = rowCount(points, "points");
    load(levelsFor(level, reader_->depth()));
    auto out = py::array_t<bool>(py::ssize_t(n));
    const double* p = points.data();
    bool* result = out.mutable_data();
    const WorldTransform t = reader_->transform();
    const double cell = std::ldexp(t.voxelSize, reader_->depth() - level);
    {
      py::gil_scoped_release release;
      std::vector<std::array<int64_t, 3>> cells(n);
      for (size_t i = 0; i < n; ++i) {
        for (int a = 0; a < 3; ++a) {
          const double v = std::floor((p[3 * i + a] - t.origin[a]) / cell);
          const bool finite = std::isfinite(v) && std::abs(v) < 0x1p62;
          cells[i][a] = finite ? int64_t(v) : -1;  // -1: outside the grid
        }
      }
      cellsOccupied(levels(), level, cells, result);
      reader_->throwIfChanged();
    }
    return out;
  }

  py::tuple raycast(const Rows& origins, const Rows& directions, double tMax, int threads) {
    const size_t no = rowCount(origins, "origins"), nd = rowCount(directions, "directions");
    if (no != 1 && nd != 1 && no != nd)
      throw Error(ErrorKind::Usage,
                  std::to_string(no) + " origins for " + std::to_string(nd) + " directions");
    if (std::isnan(tMax)) throw Error(ErrorKind::Usage, "t_max is NaN");
    const size_t n = std::max(no, nd);
    load(reader_->levelCount());
    const Tracer& tracer = dagTracer();
    auto distance = py::array_t<double>(py::ssize_t(n));
    auto hit = py::array_t<bool>(py::ssize_t(n));
    py::array_t<int32_t> voxel({py::ssize_t(n), py::ssize_t(3)});
    py::array_t<int8_t> normal({py::ssize_t(n), py::ssize_t(3)});
    const double *o = origins.data(), *d = directions.data();
    double* dist = distance.mutable_data();
    bool* hits = hit.mutable_data();
    int32_t* vox = voxel.mutable_data();
    int8_t* nor = normal.mutable_data();
    const WorldTransform t = reader_->transform();
    for (size_t i = 0; i < nd; ++i) {
      const double* di = d + 3 * i;
      if (!std::isfinite(di[0]) || !std::isfinite(di[1]) || !std::isfinite(di[2]) ||
          (di[0] == 0 && di[1] == 0 && di[2] == 0))
        throw Error(ErrorKind::Usage, "direction " + std::to_string(i) + " is zero or not finite");
    }
    for (size_t i = 0; i < 3 * no; ++i)
      if (!std::isfinite(o[i]))
        throw Error(ErrorKind::Usage, "origin " + std::to_string(i / 3) + " is not finite");
    {
      py::gil_scoped_release release;
      constexpr size_t kBatch = 64;  // rays traced together (Tracer::traceMany)
      std::atomic<size_t> next{0};
      const int cores = int(std::max(1u, std::thread::hardware_concurrency()));
      // More threads than 4 per core add nothing, and a thread that cannot
      // start (threads=100000) would end the process in onThreads.
      threads = threads <= 0 ? cores : std::min(threads, 4 * cores);
      threads = int(std::min<size_t>(size_t(threads), (n + kBatch - 1) / kBatch));
      onThreads(std::max(threads, 1), [&](int) {
        std::array<std::array<double, 3>, kBatch> vo, vd;
        std::array<RayHit, kBatch> out;
        for (size_t begin; (begin = next.fetch_add(kBatch)) < n;) {
          const size_t count = std::min(kBatch, n - begin);
          for (size_t k = 0; k < count; ++k) {
            const double* oi = o + 3 * (no == 1 ? 0 : begin + k);
            const double* di = d + 3 * (nd == 1 ? 0 : begin + k);
            for (int a = 0; a < 3; ++a)
              vo[k][a] = (oi[a] - t.origin[a]) / t.voxelSize, vd[k][a] = di[a] / t.voxelSize;
          }
          tracer.traceMany(RayBatch({vo.data(), count}, {vd.data(), count}), tMax, 0, 0,
                           {out.data(), count});
          for (size_t k = 0; k < count; ++k) {
            const size_t i = begin + k;
            const RayHit& h = out[k];
            hits[i] = h.hit;
            dist[i] = h.hit ? h.t : std::numeric_limits<double>::infinity();
            for (int a = 0; a < 3; ++a) {
              vox[3 * i + a] = h.hit ? int32_t(h.voxel[a]) : -1;
              nor[3 * i + a] = h.hit && a == h.axis ? int8_t(h.normalSign) : int8_t(0);
            }
          }
        }
      });
      reader_->throwIfChanged();
    }
    return py::make_tuple(distance, hit, voxel, normal);
  }

 private:
  const Tracer& dagTracer() {
    py::gil_scoped_release release;
    std::lock_guard lock(mutex_);
    // A compact file's levels are traced where they lie, not expanded.
    if (!tracer_)
      tracer_ = reader_->compact() ? makeCompactTracer(reader_->depth(), reader_->compactLevels())
                                   : makeDagTracer(reader_->view(), DagLayout::InPlace);
    return *tracer_;
  }

  const ColourAttribute& colourAttribute() {
    std::lock_guard lock(mutex_);
    return reader_->colour();
  }

  // The levels loaded, for the walks of cells.h.
  LoadedLevels levels() const {
    return {reader_->depth(), &reader_->view(), reader_->compactLevels()};
  }

  std::unique_ptr<LevelReader> reader_;
  std::unique_ptr<Tracer> tracer_;
  std::mutex mutex_;  // loads, the tracer and the colour, for threads that share a Dag
};

}  // namespace

}  // namespace svodag::python

PYBIND11_MODULE(_svodag, m) {
  using svodag::python::NativeDag;
  m.doc() = "The native part of the svodag package; use the svodag module.";
  m.attr("__version__") = SVODAG_VERSION;
  // The pybind11 the module was compiled with: before 2.12 it does not support
  // numpy 2, and reads its arrays wrongly (svodag/__init__.py refuses that pairing).
  m.attr("pybind11_version") = py::make_tuple(PYBIND11_VERSION_MAJOR, PYBIND11_VERSION_MINOR);
  static py::exception<svodag::Error> error(m, "Error");
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const svodag::Error& e) {
      py::object value = py::handle(error.ptr())(e.what());
      value.attr("exit_code") = int(e.kind());
      PyErr_SetObject(error.ptr(), value.ptr());
    }
  });
  py::class_<NativeDag>(m, "NativeDag")
      .def_static("open_file", &NativeDag::openFile, py::arg("path"))
      .def_static("open_fetched", &NativeDag::openFetched, py::arg("name"), py::arg("size"),
                  py::arg("fetch"))
      .def_property_readonly("depth", [](const NativeDag& d) { return d.reader().depth(); })
      .def_property_readonly("origin",
                             [](const NativeDag& d) { return d.reader().transform().origin; })
      .def_property_readonly("voxel_size",
                             [](const NativeDag& d) { return d.reader().transform().voxelSize; })
      .def_property_readonly("voxel_count",
                             [](const NativeDag& d) { return d.reader().voxelCount(); })
      .def_property_readonly("file_bytes",
                             [](const NativeDag& d) { return d.reader().fileBytes(); })
      .def_property_readonly(
          "metadata_json", [](const NativeDag& d) { return py::bytes(d.reader().metadataJson()); })
      .def_property_readonly("nodes_per_level",
                             [](const NativeDag& d) { return d.reader().nodesPerLevel(); })
      .def_property_readonly("compact", [](const NativeDag& d) { return d.reader().compact(); })
      .def_property_readonly("symmetry_group", &NativeDag::symmetryGroup)
      .def_property_readonly("has_colour",
                             [](const NativeDag& d) { return d.reader().hasColour(); })
      .def_property_readonly("colour_error", &NativeDag::colourError)
      .def_property_readonly("levels_loaded",
                             [](const NativeDag& d) { return d.reader().loaded(); })
      .def("prefix_bytes",
           [](const NativeDag& d, int count) { return d.reader().prefixBytes(count); })
      .def("load", &NativeDag::load, py::arg("count"))
      .def("voxels", &NativeDag::voxels, py::arg("level"), py::arg("box"))
      .def("colours", &NativeDag::colours, py::arg("level"))
      .def("dense", &NativeDag::dense, py::arg("box"), py::arg("level"))
      .def("contains", &NativeDag::contains, py::arg("points"), py::arg("level"))
      .def("raycast", &NativeDag::raycast, py::arg("origins"), py::arg("directions"),
           py::arg("t_max"), py::arg("threads"));
}
