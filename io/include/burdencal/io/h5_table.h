// Column tables in HDF5 files: bulk data beside the JSON summaries (DESIGN.md, data contracts).
//
// A table is a group with one 1-D double dataset per column plus `units` attributes, e.g. a
// tracked trajectory (/track/t_s, /track/x_px, ...). Files are written atomically.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace burdencal::io {

struct H5Column {
  std::string name;
  std::string units;
  std::vector<double> values;
};

struct H5Table {
  std::string group;  // e.g. "track"
  std::vector<H5Column> columns;
  std::map<std::string, std::string> attributes;  // string attributes on the group
};

// Writes the tables into a new file at `path` (temp name + rename).
void WriteH5Tables(const std::filesystem::path& path, const std::vector<H5Table>& tables);

// Reads one column back (tests and later tools); throws InputError when absent.
std::vector<double> ReadH5Column(const std::filesystem::path& path, const std::string& group,
                                 const std::string& column);

}  // namespace burdencal::io
