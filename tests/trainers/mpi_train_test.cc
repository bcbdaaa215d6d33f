// MPI data parallelism: `mpirun -np 2 dq train` with global batch B gives the loss curve and
// the weights of one process with batch B (up to float summation order), on a dataset whose
// last batch of every epoch has one sample (so one rank takes part with a zero-weight
// sample); only rank 0 writes; an error on the ranks ends the job instead of hanging it.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "data_formats/safetensors.h"
#include "tests/testing/testing.h"
#include "tests/trainers/train_fixture.h"

namespace dq::trainers {
namespace {

namespace stdfs = std::filesystem;

int run(const std::string& cmd) {
  int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

std::string mpirun(int np) {
  // Root in CI containers; shared memory without the CMA mechanism containers often forbid;
  // one compute thread per rank on a 2-core machine.
  return fmt::format(
      "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_btl_vader_single_copy_mechanism=none "
      "DQ_THREADS=1 timeout 300 '{}' -np {} --oversubscribe '{}' train",
      DQ_MPIEXEC, np, DQ_BIN);
}

std::vector<std::vector<double>> read_csv(const stdfs::path& p) {
  std::vector<std::vector<double>> rows;
  std::istringstream in(fs::read_file(p));
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    std::vector<double> r;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) r.push_back(cell.empty() ? std::nan("") : std::stod(cell));
    rows.push_back(r);
  }
  return rows;
}

TEST(MpiTrain, TwoRanksMatchOneProcess) {
  dq::testing::TempDir tmp;
  testing::write_dataset(tmp / "ds", 3);  // 2 training episodes, 14 samples
  const std::string set = " --set train.batch_size=13";  // batches 13, 1
  ASSERT_EQ(run(fmt::format("DQ_THREADS=1 '{}' train {}{} --quiet", DQ_BIN, testing::tiny_args(tmp / "ds", tmp / "one", 3), set)), 0);
  ASSERT_EQ(run(fmt::format("{} {}{}", mpirun(2), testing::tiny_args(tmp / "ds", tmp / "two", 3), set)), 0);

  auto a = read_csv(tmp / "one" / "loss.csv"), b = read_csv(tmp / "two" / "loss.csv");
  ASSERT_EQ(a.size(), 3u);
  ASSERT_EQ(b.size(), a.size());
  for (size_t i = 0; i < a.size(); ++i)
    for (size_t j = 3; j < a[i].size(); ++j) {  // loss, arm, hand, val
      if (std::isnan(a[i][j])) {
        EXPECT_TRUE(std::isnan(b[i][j]));
        continue;
      }
      EXPECT_NEAR(b[i][j], a[i][j], 1e-4 * std::abs(a[i][j]) + 1e-6) << "epoch " << i << " column " << j;
    }
  // A different split of the same batches would change the curve: the runs are not trivially equal.
  EXPECT_GT(a[0][3], a[2][3]);

  auto wa = safetensors::load((tmp / "one" / "policy.safetensors").string());
  auto wb = safetensors::load((tmp / "two" / "policy.safetensors").string());
  ASSERT_EQ(wa.tensors.size(), wb.tensors.size());
  // Adam moves every weight by about lr on its first steps whatever the gradient's size, so a
  // weight whose gradient is ~0 may move either way on different summation orders; compare the
  // weights as a whole (relative L2) and count the weights that moved apart.
  double d2 = 0, w2 = 0, max_diff = 0;
  int64_t n = 0, apart = 0;
  for (const auto& [name, t] : wa.tensors) {
    ASSERT_TRUE(wb.tensors.count(name)) << name;
    auto x = safetensors::to_floats(t, name), y = safetensors::to_floats(wb.tensors.at(name), name);
    ASSERT_EQ(x.size(), y.size()) << name;
    for (size_t i = 0; i < x.size(); ++i) {
      double d = std::abs(double(x[i]) - y[i]);
      d2 += d * d;
      w2 += double(x[i]) * x[i];
      max_diff = std::max(max_diff, d);
      apart += d > 1e-4;
      ++n;
    }
  }
  std::printf("weights: relative L2 difference %.3g, %lld of %lld differ by > 1e-4, largest %.3g\n", std::sqrt(d2 / w2),
              static_cast<long long>(apart), static_cast<long long>(n), max_diff);
  // Measured: 6e-5 and 16 of 237,231. (A stand-in sample that leaked gradient gave 5.6e-3 and 15,677.)
  EXPECT_LT(std::sqrt(d2 / w2), 1e-3);
  EXPECT_LT(apart, n / 1000);
  auto prov = nlohmann::json::parse(fs::read_file(tmp / "two" / "provenance.json"));
  EXPECT_EQ(prov.dump().find("\"processes\":2") != std::string::npos, true) << prov.dump();
}

TEST(MpiTrain, AnErrorEndsTheJob) {
  dq::testing::TempDir tmp;
  testing::write_dataset(tmp / "ds", 2);
  // code needs --quant: every rank refuses; the job must end (not hang) with a failure.
  int rc = run(fmt::format("{} {} 2>/dev/null", mpirun(2), testing::tiny_args(tmp / "ds", tmp / "run", 1, "code")));
  EXPECT_NE(rc, 0);
  EXPECT_NE(rc, 124) << "timed out: the ranks hung";
  EXPECT_FALSE(stdfs::exists(tmp / "run" / "policy.safetensors"));
}

}  // namespace
}  // namespace dq::trainers
