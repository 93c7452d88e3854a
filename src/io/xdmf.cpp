#include "io/xdmf.hpp"

#include <cstdio>
#include <filesystem>
#include <sstream>

#include "io/durable.hpp"
#include "io/h5util.hpp"
#include "io/snapshot_io.hpp"

namespace hf {

namespace fs = std::filesystem;

namespace {

struct Entry {
  std::string file;  // relative to the run directory
  double time = 0;
  std::uint64_t grains = 0;
  bool single = false;
};

Entry entry_of(const std::string& path, const fs::path& dir) {
  Entry e;
  e.file = fs::relative(path, dir).generic_string();
  try {
    h5::Handle f = h5::open_file(path);
    if (h5::read_attr_string(f, "format") != "hopperflow-snapshot-1")
      throw IoError("not a hopperflow snapshot (format attribute)");
    e.time = h5::read_attr_double(f, "time");
    e.single = h5::has_attr(f, "precision") && h5::read_attr_string(f, "precision") == "single";
    e.grains = h5::rows_of(f, "id", 1);
  } catch (const IoError& err) {
    throw IoError("snapshot " + path + ": " + err.what());
  }
  return e;
}

void data_item(std::ostringstream& o, const Entry& e, const char* set, const char* type,
               int precision, int cols) {
  o << "        <DataItem Dimensions=\"" << e.grains;
  if (cols > 1) o << ' ' << cols;
  o << "\" NumberType=\"" << type << "\" Precision=\"" << precision << "\" Format=\"HDF\">"
    << e.file << ":/" << set << "</DataItem>\n";
}

}  // namespace

std::size_t write_xdmf_index(const std::string& run_dir) {
  const fs::path dir(run_dir);
  std::ostringstream o;
  o.precision(17);
  o << "<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n"
    << "<!-- hopperflow: the snapshots of this run as one time series (open this file in "
       "ParaView) -->\n"
    << "<Xdmf Version=\"2.0\">\n  <Domain>\n"
    << "    <Grid Name=\"grains\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  const auto files = list_snapshots(run_dir);
  for (const auto& path : files) {
    const Entry e = entry_of(path, dir);
    const int real = e.single ? 4 : 8;
    o << "    <Grid Name=\"" << fs::path(e.file).stem().string() << "\" GridType=\"Uniform\">\n"
      << "      <Time Value=\"" << e.time << "\"/>\n"
      << "      <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << e.grains
      << "\" NodesPerElement=\"1\"/>\n"
      << "      <Geometry GeometryType=\"XYZ\">\n";
    data_item(o, e, "position", "Float", real, 3);
    o << "      </Geometry>\n";
    const struct {
      const char *name, *kind, *type;
      int precision, cols;
    } attrs[] = {{"radius", "Scalar", "Float", real, 1},
                 {"id", "Scalar", "UInt", 4, 1},
                 {"velocity", "Vector", "Float", real, 3},
                 {"angular_velocity", "Vector", "Float", real, 3}};
    for (const auto& a : attrs) {
      o << "      <Attribute Name=\"" << a.name << "\" AttributeType=\"" << a.kind
        << "\" Center=\"Node\">\n";
      data_item(o, e, a.name, a.type, a.precision, a.cols);
      o << "      </Attribute>\n";
    }
    o << "    </Grid>\n";
  }
  o << "    </Grid>\n  </Domain>\n</Xdmf>\n";
  durable::write_file((dir / "snapshots.xmf").string(), o.str(), "text");
  return files.size();
}

}  // namespace hf
