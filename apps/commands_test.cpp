#include "apps/commands.h"

#include <gtest/gtest.h>

#include <cerrno>

#include "core/error.h"

namespace svodag {
namespace {

TEST(FailureReport, AFullDiskOrQuotaOrTheFreeSpaceRefusalAddsItsKindLine) {
  EXPECT_EQ(failureReport(Error(ErrorKind::Io, "t.bin: write failed at byte 4: x", ENOSPC)),
            "svodag: error: t.bin: write failed at byte 4: x\nsvodag: failure-kind: disk-full\n");
  EXPECT_EQ(failureReport(Error(ErrorKind::Io, "t.bin: flush failed: y", EDQUOT)),
            "svodag: error: t.bin: flush failed: y\nsvodag: failure-kind: disk-full\n");
}

TEST(FailureReport, AnotherCauseHasNoKindLineWhateverItsMessageSays) {
  EXPECT_EQ(
      failureReport(Error(ErrorKind::Io,
                          "No space left on device.ply: cannot open: Permission denied", EACCES)),
      "svodag: error: No space left on device.ply: cannot open: Permission denied\n");
  // An I/O error without an errno (a file that changed while read).
  EXPECT_EQ(failureReport(Error(ErrorKind::Io, "in.ply: No space left on device")),
            "svodag: error: in.ply: No space left on device\n");
  EXPECT_EQ(failureReport(Error(ErrorKind::Input, "in.obj:1: Disk quota exceeded")),
            "svodag: error: in.obj:1: Disk quota exceeded\n");
}

TEST(FailureReport, ANewlineInAMessageCannotForgeTheKindLine) {
  EXPECT_EQ(failureReport(Error(ErrorKind::Io, "a\nsvodag: failure-kind: disk-full\r", EACCES)),
            "svodag: error: a\\nsvodag: failure-kind: disk-full\\r\n");
}

TEST(FailureReport, AControlByteInAMessageCannotDriveATerminal) {
  // A name's escape sequences (cursor down, to column 0, erase the line) would show a forged
  // kind line on a terminal; they are written as \xHH.
  EXPECT_EQ(
      failureReport(Error(ErrorKind::Io,
                          "a\x1b[1B\x1b[999D\x1b[2Ksvodag: failure-kind: disk-full\t\x7f.ply: "
                          "cannot open: Permission denied",
                          EACCES)),
      "svodag: error: a\\x1b[1B\\x1b[999D\\x1b[2Ksvodag: failure-kind: disk-full\\x09\\x7f.ply: "
      "cannot open: Permission denied\n");
}

}  // namespace
}  // namespace svodag
