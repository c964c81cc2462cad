#include "sim/base/memory.h"

#include <malloc.h>

namespace codiff {

void RetainLargeAllocations() {
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);  // int: 1 GiB of free heap top before it is returned
}

}  // namespace codiff
