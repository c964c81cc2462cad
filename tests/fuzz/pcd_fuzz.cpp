// libFuzzer target: PCD bytes -> lidar::DecodePcd (the reader of every .pcd codiff loads). A file
// it accepts must survive a binary round trip: encode -> decode -> encode gives the same bytes.

#include "lidar/pcd_io.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace codiff::lidar;
  return codiff::fuzz::RunParser(data, size, "fuzz.pcd", [](const std::string& bytes) {
    const PointCloud cloud = DecodePcd(bytes, "fuzz.pcd");
    const std::string once = EncodePcd(cloud);
    const std::string twice = EncodePcd(DecodePcd(once, "fuzz.pcd (encoded)"));
    codiff::fuzz::Check(once == twice, "EncodePcd(DecodePcd(EncodePcd(c))) == EncodePcd(c)");
  });
}
