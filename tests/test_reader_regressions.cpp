// Regression tests of the readers' bugs found by the fuzz targets (fuzz/, scripts/fuzz.sh) and
// while writing them: each input was accepted wrongly, crashed or escaped as another exception
// type; now each is the reader's documented error.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

#include "analysis/run_input.hpp"
#include "io/h5util.hpp"
#include "io/snapshot_io.hpp"

namespace {

namespace fs = std::filesystem;

fs::path scratch(const std::string& name) {
  const fs::path d =
      fs::path(testing::TempDir()) / ("hf_reader_regr_" + std::to_string(::getpid())) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no error)";
}

// fuzz_run_json: a value of the wrong JSON type escaped as nlohmann::json::type_error (an
// uncaught exception, std::terminate in `hopperflow analyze`).
TEST(ReaderRegressions, RunJsonValueOfWrongTypeIsAnAnalysisError) {
  for (const std::string text : {R"({"dt": 2e-06, "format": 1})",
                                 R"({"format": "hopperflow-run-1", "gravity": ["a", 0, 0]})"}) {
    const fs::path d = scratch("runjson");
    std::ofstream(d / "run.json") << text;
    EXPECT_THROW(hf::analysis::read_run_info(d.string()), hf::analysis::AnalysisError) << text;
  }
}

// A snapshot whose dataset "id" has 3 dimensions: rows_of() let HDF5 write 3 extents into a
// 2-element array (a stack overflow); a scalar dataset made read_array() write one element into
// an empty vector. Both are now IoErrors naming the dataset.
void snapshot_with_id(const fs::path& path, int rank, const hsize_t* dims, bool chunked) {
  const std::string image = hf::h5::build_image([&](hid_t f) {
    hf::h5::write_attr_string(f, "format", "hopperflow-snapshot-1");
    hf::h5::write_attr_double(f, "time", 0);
    hf::h5::write_attr_int(f, "step", 0);
    const hid_t space = rank == 0 ? H5Screate(H5S_SCALAR) : H5Screate_simple(rank, dims, nullptr);
    const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    if (chunked) {
      const hsize_t chunk[1] = {1024};
      H5Pset_chunk(dcpl, 1, chunk);
    }
    const hid_t set = H5Dcreate2(f, "id", H5T_NATIVE_UINT32, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    ASSERT_GE(set, 0);
    H5Dclose(set);
    H5Pclose(dcpl);
    H5Sclose(space);
  });
  std::ofstream(path, std::ios::binary) << image;
}

TEST(ReaderRegressions, DatasetOfThreeDimensionsIsAnIoError) {
  const fs::path p = scratch("rank3") / "snap.h5";
  const hsize_t dims[3] = {2, 3, 4};
  snapshot_with_id(p, 3, dims, false);
  const std::string m = message_of([&] { hf::read_snapshot(p.string()); });
  EXPECT_NE(m.find("dataset id has 3 dimensions, expected 1 or 2"), std::string::npos) << m;
}

TEST(ReaderRegressions, ScalarDatasetIsAnIoError) {
  const fs::path p = scratch("rank0") / "snap.h5";
  snapshot_with_id(p, 0, nullptr, false);
  const std::string m = message_of([&] { hf::read_snapshot(p.string()); });
  EXPECT_NE(m.find("dataset id has 0 dimensions"), std::string::npos) << m;
}

// A row count far beyond what the file stores (a damaged extent, or a chunked dataset never
// written) was allocated as asked: 2^40 rows are terabytes (std::bad_alloc or the OOM killer).
TEST(ReaderRegressions, RowCountBeyondTheStoredBytesIsAnIoError) {
  const fs::path p = scratch("huge") / "snap.h5";
  const hsize_t dims[1] = {hsize_t(1) << 40};
  snapshot_with_id(p, 1, dims, true);
  const std::string m = message_of([&] { hf::read_snapshot(p.string()); });
  EXPECT_NE(m.find("dataset id claims 1099511627776 rows"), std::string::npos) << m;
}

}  // namespace
