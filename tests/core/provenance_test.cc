#include "core/provenance.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"

namespace dq {
namespace {

TEST(Provenance, RecordsCommandVersionAndInputHashes) {
  auto dir = std::filesystem::temp_directory_path() / ("dq-prov-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  set_command_line({"dq", "quantize", "--data", "my data", "it's"});
  EXPECT_EQ(command_line_string(), "dq quantize --data 'my data' 'it'\\''s'");
  fs::make_dirs(dir);
  fs::atomic_write(dir / "in.bin", "abc");
  write_provenance(dir.string(), {{"dataset", (dir / "in.bin").string(), sha256_file((dir / "in.bin").string())}},
                   {{"epochs", 3}});
  auto j = nlohmann::json::parse(fs::read_file(dir / "provenance.json"));
  EXPECT_EQ(j["command"], command_line_string());
  EXPECT_EQ(j["argv"][3], "my data");
  EXPECT_FALSE(j["dq_version"].get<std::string>().empty());
  EXPECT_FALSE(j["dq_commit"].get<std::string>().empty());
  EXPECT_EQ(j["inputs"][0]["sha256"], "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(j["epochs"], 3);
  // No temp file is left behind by the atomic write.
  for (auto& e : std::filesystem::directory_iterator(dir)) EXPECT_FALSE(fs::is_temp_name(e.path().filename().string()));
  EXPECT_THROW(sha256_file((dir / "missing").string()), Error);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace dq
