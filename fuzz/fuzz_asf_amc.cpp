// libFuzzer harness: the ASF/AMC reader. The input is "ASF text \0 AMC text".
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "upe/io/asf_amc.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view all(reinterpret_cast<const char*>(data), size);
  const std::size_t split = all.find('\0');
  const std::string_view asf = all.substr(0, split);
  const std::string_view amc = split == std::string_view::npos ? std::string_view() : all.substr(split + 1);
  upe::AsfAmcOptions options;
  upe::Skeleton skel;
  upe::Motion motion;
  (void)upe::parse_asf_amc(asf, amc, options, skel, motion);
  return 0;
}
