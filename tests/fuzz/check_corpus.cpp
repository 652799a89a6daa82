// Runs the .svdag reader over the seed corpus (tests/corpus/svdag/):
//   bad-*    must be rejected with a svodag::Error (kind Format) naming the file,
//            whose message contains the fragment EXPECTED.tsv gives for it
//   valid-*  must be accepted
//   crash-*  inputs the fuzzer once crashed on: must not crash (either outcome)
// EXPECTED.tsv (written by make_corpus) has a line "NAME<TAB>FRAGMENT" per
// file; a bad-* file without one, or a line without its file, is a failure.
// Prints one line per file; exits 1 when any file breaks its rule.
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <map>
#include <span>
#include <string>
#include <vector>

#include "core/error.h"
#include "formats/svdag.h"

namespace fs = std::filesystem;

namespace {

constexpr const char* kExpectedFile = "EXPECTED.tsv";

// File name -> fragment, from EXPECTED.tsv; '#' lines and blank lines are
// comments. A malformed or repeated line is reported and counted as a failure.
std::map<std::string, std::string> readExpected(const fs::path& path, int& failures) {
  std::map<std::string, std::string> expected;
  std::ifstream in(path);
  if (!in) {
    std::cout << "FAIL    " << kExpectedFile
              << ": cannot read it (remake the corpus: ninja remake_svdag_corpus)\n";
    ++failures;
    return expected;
  }
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (line.empty() || line[0] == '#') continue;
    const size_t tab = line.find('\t');
    if (tab == std::string::npos || tab == 0) {
      std::cout << "FAIL    " << kExpectedFile << ":" << number << ": expected NAME<TAB>FRAGMENT\n";
      ++failures;
      continue;
    }
    if (!expected.emplace(line.substr(0, tab), line.substr(tab + 1)).second) {
      std::cout << "FAIL    " << kExpectedFile << ":" << number << ": a second line for "
                << line.substr(0, tab) << "\n";
      ++failures;
    }
  }
  return expected;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: svdag_check_corpus <corpus dir>\n";
    return 2;
  }
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(argv[1]))
    if (entry.is_regular_file() && entry.path().filename() != kExpectedFile)
      files.push_back(entry.path());
  std::sort(files.begin(), files.end());

  int failures = 0, bad = 0, valid = 0;
  std::map<std::string, std::string> expected =
      readExpected(fs::path(argv[1]) / kExpectedFile, failures);
  for (const fs::path& path : files) {
    const std::string fileName = path.filename().string();
    const auto expectation = expected.find(fileName);
    const bool listed = expectation != expected.end();
    const std::string fragment = listed ? expectation->second : "";
    if (listed) expected.erase(expectation);
    const bool expectBad = fileName.rfind("bad-", 0) == 0;
    const bool expectValid = fileName.rfind("valid-", 0) == 0;
    const bool regression = fileName.rfind("crash-", 0) == 0;
    if (!expectBad && !expectValid && !regression) {
      std::cout << "skip    " << fileName << " (not bad-*, valid-* or crash-*)\n";
      continue;
    }
    std::ifstream in(path, std::ios::binary);
    const std::vector<char> raw((std::istreambuf_iterator<char>(in)),
                                std::istreambuf_iterator<char>());
    std::vector<uint64_t> aligned((raw.size() + 7) / 8);  // the reader views sections as words
    if (!raw.empty()) std::memcpy(aligned.data(), raw.data(), raw.size());
    const std::span<const uint8_t> bytes(reinterpret_cast<const uint8_t*>(aligned.data()),
                                         raw.size());

    std::string verdict, message;
    bool ok = false;
    try {
      const svodag::SvdagContents contents = svodag::parseSvdag(bytes, path.string());
      message = "accepted, " + std::to_string(contents.voxelCount) + " voxels";
      ok = !expectBad && fragment.empty();
      if (!fragment.empty())
        message += "  [" + std::string(kExpectedFile) + " expects \"" + fragment + "\"]";
    } catch (const svodag::Error& e) {
      message = e.what();
      const bool named = message.find(fileName) != std::string::npos;
      const bool format = e.kind() == svodag::ErrorKind::Format;
      // A bad-* file must be listed with a fragment; any listed fragment must be in the message.
      const bool explained =
          expectBad ? listed && !fragment.empty() && message.find(fragment) != std::string::npos
                    : fragment.empty() || message.find(fragment) != std::string::npos;
      ok = (expectBad || regression) && named && format && explained;
      if (!named) message += "  [the message does not name the file]";
      if (!format) message += "  [error kind is not Format]";
      if (expectBad && !listed)
        message += "  [no line for it in " + std::string(kExpectedFile) + "]";
      else if (expectBad && fragment.empty())
        message += "  [" + std::string(kExpectedFile) + " gives no fragment for it]";
      else if (!explained)
        message += "  [the message lacks \"" + fragment + "\" (" + kExpectedFile + ")]";
    } catch (const std::exception& e) {
      message = std::string("exception other than svodag::Error: ") + e.what();
    }
    verdict = ok ? "ok      " : "FAIL    ";
    failures += !ok;
    bad += expectBad;
    valid += expectValid;
    std::cout << verdict << fileName << ": " << message << "\n";
  }
  for (const auto& [name, fragment] : expected) {
    std::cout << "FAIL    " << name << ": listed in " << kExpectedFile
              << " but not in the corpus\n";
    ++failures;
  }
  if (bad == 0 || valid == 0) {
    std::cout << "FAIL    the corpus needs at least one bad-* and one valid-* file (found " << bad
              << " and " << valid << ")\n";
    ++failures;
  }
  std::cout << files.size() << " files, " << failures << " failure(s)\n";
  return failures ? 1 : 0;
}
