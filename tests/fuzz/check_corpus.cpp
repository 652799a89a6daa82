// Runs the .svdag reader over the seed corpus (tests/corpus/svdag/):
//   bad-*    must be rejected with a svodag::Error (kind Format) naming the file
//   valid-*  must be accepted
//   crash-*  inputs the fuzzer once crashed on: must not crash (either outcome)
// Prints one line per file; exits 1 when any file breaks its rule.
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <span>
#include <string>
#include <vector>

#include "core/error.h"
#include "formats/svdag.h"

namespace fs = std::filesystem;

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: svdag_check_corpus <corpus dir>\n";
    return 2;
  }
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(argv[1]))
    if (entry.is_regular_file()) files.push_back(entry.path());
  std::sort(files.begin(), files.end());

  int failures = 0, bad = 0, valid = 0;
  for (const fs::path& path : files) {
    const std::string fileName = path.filename().string();
    const bool expectBad = fileName.rfind("bad-", 0) == 0;
    const bool expectValid = fileName.rfind("valid-", 0) == 0;
    const bool regression = fileName.rfind("crash-", 0) == 0;
    if (!expectBad && !expectValid && !regression) {
      std::cout << "skip    " << fileName << " (not bad-*, valid-* or crash-*)\n";
      continue;
    }
    std::ifstream in(path, std::ios::binary);
    const std::vector<char> raw((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::vector<uint64_t> aligned((raw.size() + 7) / 8);  // the reader views sections as words
    if (!raw.empty()) std::memcpy(aligned.data(), raw.data(), raw.size());
    const std::span<const uint8_t> bytes(reinterpret_cast<const uint8_t*>(aligned.data()), raw.size());

    std::string verdict, message;
    bool ok = false;
    try {
      const svodag::SvdagContents contents = svodag::parseSvdag(bytes, path.string());
      message = "accepted, " + std::to_string(contents.voxelCount) + " voxels";
      ok = !expectBad;
    } catch (const svodag::Error& e) {
      message = e.what();
      const bool named = message.find(fileName) != std::string::npos;
      const bool format = e.kind() == svodag::ErrorKind::Format;
      ok = (expectBad || regression) && named && format;
      if (!named) message += "  [the message does not name the file]";
      if (!format) message += "  [error kind is not Format]";
    } catch (const std::exception& e) {
      message = std::string("exception other than svodag::Error: ") + e.what();
    }
    verdict = ok ? "ok      " : "FAIL    ";
    failures += !ok;
    bad += expectBad;
    valid += expectValid;
    std::cout << verdict << fileName << ": " << message << "\n";
  }
  if (bad == 0 || valid == 0) {
    std::cout << "FAIL    the corpus needs at least one bad-* and one valid-* file (found " << bad << " and " << valid
              << ")\n";
    ++failures;
  }
  std::cout << files.size() << " files, " << failures << " failure(s)\n";
  return failures ? 1 : 0;
}
