#pragma once
// Keeping large freed buffers in the process for reuse.
//
// glibc serves allocations above its mmap threshold (dynamic, at most 32 MiB) with fresh mmap
// pages and unmaps them on free, so every BEV tensor of that size (three agents' 192-channel maps
// are 33 MiB) is faulted in page by page again on each use — about 10 µs per 4 KiB page on a
// virtual machine, 100 ms per tensor. Serving them from the heap and not trimming it keeps
// the pages mapped once touched.

namespace codiff {

/// Raises the mmap and trim thresholds to 1 GiB. Call once, at the start of main.
void RetainLargeAllocations();

}  // namespace codiff
