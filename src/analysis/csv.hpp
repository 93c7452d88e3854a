// Minimal CSV writer for the analysis outputs: header row, numeric rows, "nan" for missing.
// The rows are built in memory and commit() writes the file durably (io/durable.hpp: checked
// writes, fsync, rename), so an output file is whole or absent, never half written.
#pragma once

#include <cmath>
#include <cstdio>
#include <initializer_list>
#include <string>
#include <vector>

#include "analysis/run_input.hpp"
#include "io/durable.hpp"

namespace hf::analysis {

// An analysis output written durably; throws AnalysisError naming the file and the reason.
inline void write_output(const std::string& path, const std::string& text) {
  try {
    durable::write_file(path, text, "text");
  } catch (const IoError& e) {
    throw AnalysisError("cannot write " + path + ": " + e.what());
  }
}

class CsvWriter {
 public:
  CsvWriter(const std::string& path, const std::vector<std::string>& header) : path_(path) {
    for (std::size_t i = 0; i < header.size(); ++i) (text_ += i ? "," : "") += header[i];
    text_ += '\n';
    cols_ = header.size();
  }
  void row(std::initializer_list<double> v) { row(std::vector<double>(v)); }
  void row(const std::vector<double>& v) {
    char buf[40];
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (i) text_ += ',';
      if (std::isnan(v[i])) {
        text_ += "nan";
      } else {
        std::snprintf(buf, sizeof buf, "%.10g", v[i]);
        text_ += buf;
      }
    }
    text_ += '\n';
  }
  std::size_t columns() const { return cols_; }
  // Throws AnalysisError naming the file and the reason.
  void commit() const { write_output(path_, text_); }

 private:
  std::string path_, text_;
  std::size_t cols_ = 0;
};

}  // namespace hf::analysis
