// Allocator settings for the programs that move megabyte messages (server, client, benchmark baseline).
// glibc serves allocations above 128 KiB with mmap and gives freed memory back (munmap / madvise) at once, so
// every 1.5 MiB request is page-faulted in again (BENCHMARK.md, "Serving overhead", has what that cost).
// Memory stays with the process for reuse instead (resident memory levels off at the working set;
// process_resident_memory_bytes shows it).
#pragma once

#include <malloc.h>

namespace i2p::api {

inline void tune_allocator_for_large_messages() {
  mallopt(M_MMAP_THRESHOLD, 32 << 20);   // bytes: larger blocks still come from mmap
  mallopt(M_TRIM_THRESHOLD, 256 << 20);  // bytes of free heap kept before trimming
}

}  // namespace i2p::api
