#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <set>

#include "qmap/errors.h"
#include "qmap_app/job_store.h"

using namespace qmap::app;
namespace fs = std::filesystem;

namespace {
struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() / ("qmap-store-" + new_job_id());
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
};
}  // namespace

TEST_CASE("job ids are random 128-bit hex and validated", "[store]") {
  std::set<std::string> ids;
  for (int i = 0; i < 1000; ++i) {
    const std::string id = new_job_id();
    CHECK(parse_job_id(id) == id);
    ids.insert(id);
  }
  CHECK(ids.size() == 1000);
  for (const char* bad : {"", "../../etc/passwd", "0123456789ABCDEF0123456789abcdef",
                          "0123456789abcdef0123456789abcde", "0123456789abcdef0123456789abcdef0",
                          "0123456789abcdef/123456789abcdef"})
    CHECK_FALSE(parse_job_id(bad).has_value());
}

TEST_CASE("a job goes from queued to succeeded with its files", "[store]") {
  TempDir dir;
  auto store = JobStore::open(dir.path);
  const JobRecord created =
      store->create("alice", R"({"target_vertices":5000})", "obj", 8, 6, "v 0 0 0\n");
  CHECK(created.status == JobStatus::Queued);
  CHECK(store->read_file(created.id, "input.obj") == std::string("v 0 0 0\n"));
  CHECK(store->count(JobStatus::Queued) == 1);

  const auto claimed = store->claim_next();
  REQUIRE(claimed);
  CHECK(claimed->id == created.id);
  CHECK(claimed->status == JobStatus::Running);
  CHECK(claimed->attempts == 1);
  CHECK_FALSE(store->claim_next());

  store->set_progress(created.id, "simplify", 0.25);
  CHECK(store->get(created.id)->stage == "simplify");
  CHECK(store->get(created.id)->progress == Approx(0.25));

  store->succeed(created.id, {{"result.obj", "f 1 2 3 4\n"}, {"metrics.json", "{}"}});
  const JobRecord done = *store->get(created.id);
  CHECK(done.status == JobStatus::Succeeded);
  CHECK(done.finished_at >= done.started_at);
  CHECK(done.options_json == R"({"target_vertices":5000})");
  CHECK(store->read_file(created.id, "result.obj") == std::string("f 1 2 3 4\n"));
  CHECK_FALSE(store->cancel(created.id));  // already ended
  CHECK_FALSE(fs::exists(store->job_dir(created.id) / "result.obj.tmp"));
}

TEST_CASE("jobs running when the process died run again after reopening", "[store]") {
  TempDir dir;
  std::string id;
  {
    auto store = JobStore::open(dir.path);
    id = store->create("", "{}", "drc", 1, 1, "DRACO...").id;
    REQUIRE(store->claim_next());
    // The store goes away with the job running, as in a crash.
  }
  auto store = JobStore::open(dir.path);
  const JobRecord r = *store->get(id);
  CHECK(r.status == JobStatus::Queued);
  const auto again = store->claim_next();
  REQUIRE(again);
  CHECK(again->attempts == 2);
  store->requeue(id);
  CHECK(store->get(id)->status == JobStatus::Queued);
}

TEST_CASE("failures, cancellation, listing and expiry", "[store]") {
  TempDir dir;
  auto store = JobStore::open(dir.path);
  std::vector<std::string> ids;
  for (int i = 0; i < 5; ++i) ids.push_back(store->create("bob", "{}", "obj", 1, 1, "x").id);
  const std::string other = store->create("carol", "{}", "obj", 1, 1, "x").id;

  CHECK(store->cancel(ids[0]));
  CHECK(store->get(ids[0])->status == JobStatus::Cancelled);
  store->fail(ids[1], "invalid_mesh", "face 3 at line 9 references vertex 12");
  CHECK(store->get(ids[1])->error_code == "invalid_mesh");

  // Newest first, one owner only, paginated.
  const auto page1 = store->list("bob", std::nullopt, 2);
  REQUIRE(page1.size() == 2);
  CHECK(page1[0].id == ids[4]);
  CHECK(page1[1].id == ids[3]);
  const auto page2 = store->list("bob", std::nullopt, 10, page1.back().id);
  REQUIRE(page2.size() == 3);
  CHECK(page2[0].id == ids[2]);
  CHECK(store->list("carol", std::nullopt, 10).size() == 1);
  CHECK(store->list("bob", JobStatus::Failed, 10).size() == 1);

  // Ended jobs older than the cutoff go, with their files; live ones stay.
  CHECK(store->expire(now_ms() + 1000) == 2);
  CHECK_FALSE(store->get(ids[0]));
  CHECK_FALSE(fs::exists(store->job_dir(ids[0])));
  CHECK(store->get(ids[2]));
  CHECK(store->remove(other));
  CHECK_FALSE(fs::exists(store->job_dir(other)));
}

TEST_CASE("one store per data directory at a time", "[store]") {
  TempDir dir;
  {
    auto store = JobStore::open(dir.path);
    try {
      JobStore::open(dir.path);
      FAIL("a second open of the same directory succeeded");
    } catch (const qmap::IoError& e) {
      CHECK(e.code() == "data_dir_in_use");
    }
  }
  CHECK(JobStore::open(dir.path));  // released with the first store
}

TEST_CASE("reopening removes job folders that no record names", "[store]") {
  TempDir dir;
  std::string kept;
  {
    auto store = JobStore::open(dir.path);
    kept = store->create("", "{}", "obj", 3, 1, "v 0 0 0\n").id;
  }
  // As left by a crash between the input file and the record.
  const fs::path orphan = dir.path / "jobs" / "0123456789abcdef0123456789abcdef";
  fs::create_directories(orphan);
  { std::ofstream(orphan / "input.obj") << "v 0 0 0\n"; }
  auto store = JobStore::open(dir.path);
  CHECK_FALSE(fs::exists(orphan));
  CHECK(fs::exists(store->job_dir(kept) / "input.obj"));
}
