// The progress line (hamilton/app/progress.hpp) with a fake clock and a temporary file as the terminal:
// silent for the first two seconds of a step, then one overwritten line, throttled to one update
// per 250 ms (except completion), a new step restarts the delay, done() and the destructor erase
// the line, and a disabled Progress writes nothing.
#include <hamilton/app/progress.hpp>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <memory>
#include <string>

namespace hamilton::cli {
namespace {

using namespace std::chrono_literals;

class ProgressTest : public ::testing::Test {
 protected:
  void SetUp() override {
    file_ = std::tmpfile();
    ASSERT_NE(file_, nullptr);
  }
  void TearDown() override { std::fclose(file_); }

  std::unique_ptr<Progress> make(bool enabled = true) {
    return std::make_unique<Progress>(enabled, file_, [this] { return now_; });
  }
  // Everything written so far.
  std::string written() {
    std::fflush(file_);
    std::string s;
    std::rewind(file_);
    int c = 0;
    while ((c = std::fgetc(file_)) != EOF) s.push_back(static_cast<char>(c));
    return s;
  }

  std::FILE* file_ = nullptr;
  Progress::Clock::time_point now_{};
};

const std::string kErase = "\r\033[K";

TEST_F(ProgressTest, SilentForTheFirstTwoSecondsOfAStep) {
  auto p = make();
  p->update("batch: iteration 1", -1.0);
  now_ += 1900ms;
  p->update("batch: iteration 2", -1.0);
  p->done();
  EXPECT_EQ(written(), "");
}

TEST_F(ProgressTest, ShowsTheLatestStageAfterTwoSecondsAndThrottles) {
  auto p = make();
  p->update("reading: gyro.csv", 0.0);
  now_ += 2100ms;
  p->update("reading: gyro.csv", 0.25);
  EXPECT_EQ(written(), kErase + "reading: gyro.csv:  25.0%  (2 s)");
  now_ += 100ms;  // within 250 ms of the last line: not printed
  p->update("reading: gyro.csv", 0.30);
  EXPECT_EQ(written(), kErase + "reading: gyro.csv:  25.0%  (2 s)");
  p->update("reading: gyro.csv", 1.0);  // completion is always printed
  EXPECT_EQ(written(), kErase + "reading: gyro.csv:  25.0%  (2 s)" + kErase + "reading: gyro.csv: 100.0%  (2 s)");
}

TEST_F(ProgressTest, UnknownFractionShowsTheStageAndTheTime) {
  auto p = make();
  p->update("batch: window 1/5", -1.0);
  now_ += 3s;
  p->update("batch: window 2/5, iteration 3", -1.0);  // same step "batch": no new delay
  EXPECT_EQ(written(), kErase + "batch: window 2/5, iteration 3…  (3 s)");
}

TEST_F(ProgressTest, ANewStepClearsTheLineAndRestartsTheDelay) {
  auto p = make();
  p->update("mekf: filtering", 0.1);
  now_ += 2500ms;
  p->update("mekf: filtering", 0.9);
  const std::string shown = kErase + "mekf: filtering:  90.0%  (2 s)";
  ASSERT_EQ(written(), shown);
  now_ += 1s;
  p->update("writing: out.csv", 0.5);  // new step: the old line is erased, the new one waits
  EXPECT_EQ(written(), shown + kErase);
  now_ += 2100ms;
  p->update("writing: out.csv", 0.75);
  EXPECT_EQ(written(), shown + kErase + kErase + "writing: out.csv:  75.0%  (2 s)");
}

TEST_F(ProgressTest, DoneAndTheDestructorEraseTheLineOnce) {
  auto p = make();
  p->update("smoother: backward pass", 0.0);
  now_ += 2s;
  p->update("smoother: backward pass", 0.5);
  const std::string shown = kErase + "smoother: backward pass:  50.0%  (2 s)";
  p->done();
  p->done();
  EXPECT_EQ(written(), shown + kErase);
  p->update("smoother: backward pass", 0.6);  // same step, past the delay: shown again
  p.reset();                                  // the destructor clears it
  EXPECT_EQ(written(), shown + kErase + kErase + "smoother: backward pass:  60.0%  (2 s)" + kErase);
}

TEST_F(ProgressTest, DisabledWritesNothing) {
  auto p = make(false);
  p->update("batch: iteration 1", 0.5);
  now_ += 10s;
  p->update("batch: iteration 9", 0.9);
  p->done();
  p.reset();
  EXPECT_EQ(written(), "");
}

}  // namespace
}  // namespace hamilton::cli
