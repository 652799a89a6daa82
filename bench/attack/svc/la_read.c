// Reads every header and member of an archive with libarchive (tar, gzip), as
// service/archive.cpp does, and prints the bytes inflated: the CPU an upload costs.
//   gcc -O2 bench/attack/svc/la_read.c -o la_read -larchive && /usr/bin/time ./la_read F.tar.gz
#include <archive.h>
#include <archive_entry.h>
#include <stdio.h>
int main(int argc, char** argv) {
  struct archive* a = archive_read_new();
  archive_read_support_format_tar(a);
  archive_read_support_format_gnutar(a);
  archive_read_support_filter_gzip(a);
  if (archive_read_open_filename(a, argv[1], 1 << 16) != ARCHIVE_OK) return 2;
  struct archive_entry* e;
  long n = 0;
  char buf[65536];
  while (archive_read_next_header(a, &e) == ARCHIVE_OK) {
    ++n;
    while (archive_read_data(a, buf, sizeof buf) > 0) {
    }
  }
  printf("%ld members, %lld bytes inflated\n", n, (long long)archive_filter_bytes(a, 0));
  archive_read_free(a);
  return 0;
}
