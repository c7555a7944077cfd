// HDF5 column tables: see h5_table.h. Uses the HDF5 C++ API.
#include "burdencal/io/h5_table.h"

#include <H5Cpp.h>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"

namespace burdencal::io {

namespace {
void WriteStringAttribute(H5::H5Object& obj, const std::string& name, const std::string& value) {
  H5::StrType type(H5::PredType::C_S1, value.empty() ? 1 : value.size());
  H5::DataSpace scalar(H5S_SCALAR);
  H5::Attribute attr = obj.createAttribute(name, type, scalar);
  attr.write(type, value.empty() ? std::string(" ") : value);
}
}  // namespace

void WriteH5Tables(const std::filesystem::path& path, const std::vector<H5Table>& tables) {
  const auto tmp = TempPathFor(path);
  try {
    H5::Exception::dontPrint();
    H5::H5File file(tmp.string(), H5F_ACC_TRUNC);
    for (const auto& table : tables) {
      H5::Group group = file.createGroup("/" + table.group);
      for (const auto& [key, value] : table.attributes) WriteStringAttribute(group, key, value);
      for (const auto& col : table.columns) {
        hsize_t dims[1] = {col.values.size()};
        H5::DataSpace space(1, dims);
        H5::DataSet ds = group.createDataSet(col.name, H5::PredType::NATIVE_DOUBLE, space);
        if (!col.values.empty()) ds.write(col.values.data(), H5::PredType::NATIVE_DOUBLE);
        WriteStringAttribute(ds, "units", col.units);
      }
    }
    file.close();
  } catch (const H5::Exception& e) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw InputError(path.string(), "cannot write HDF5 file: " + e.getDetailMsg());
  }
  CommitTemp(tmp, path);
}

std::vector<double> ReadH5Column(const std::filesystem::path& path, const std::string& group,
                                 const std::string& column) {
  try {
    H5::Exception::dontPrint();
    H5::H5File file(path.string(), H5F_ACC_RDONLY);
    H5::DataSet ds = file.openDataSet("/" + group + "/" + column);
    hsize_t dims[1] = {0};
    ds.getSpace().getSimpleExtentDims(dims);
    std::vector<double> values(dims[0]);
    if (!values.empty()) ds.read(values.data(), H5::PredType::NATIVE_DOUBLE);
    return values;
  } catch (const H5::Exception& e) {
    throw InputError(path.string(),
                     fmt::format("cannot read /{}/{}: {}", group, column, e.getDetailMsg()));
  }
}

}  // namespace burdencal::io
