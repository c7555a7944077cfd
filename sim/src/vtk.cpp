// VTK legacy POLYDATA writers: see vtk.h.
#include "burdencal/sim/vtk.h"

#include <fmt/format.h>

#include <sstream>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"

namespace burdencal::sim {

namespace {
void Header(std::ostringstream& o, const std::vector<Vec3>& x) {
  o << "# vtk DataFile Version 3.0\nburdencal\nASCII\nDATASET POLYDATA\n"
    << "POINTS " << x.size() << " double\n";
  for (const auto& p : x) o << fmt::format("{:.9g} {:.9g} {:.9g}\n", p.x(), p.y(), p.z());
}

void Scalars(std::ostringstream& o, const std::string& path, size_t n,
             const std::vector<VtkScalar>& scalars) {
  o << "POINT_DATA " << n << "\n";
  for (const auto& s : scalars) {
    if (s.values.size() != n || s.name.empty() || s.name.find(' ') != std::string::npos)
      throw InputError(path, fmt::format("VTK scalar '{}' needs a name without spaces and {} "
                                         "values (has {})",
                                         s.name, n, s.values.size()));
    o << "SCALARS " << s.name << " double 1\nLOOKUP_TABLE default\n";
    for (double v : s.values) o << fmt::format("{:.9g}\n", v);
  }
}
}  // namespace

void WriteVtkSpheres(const std::string& path, const std::vector<Vec3>& x,
                     const std::vector<double>& radius, const std::vector<VtkScalar>& scalars) {
  std::ostringstream o;
  Header(o, x);
  o << "VERTICES " << x.size() << " " << 2 * x.size() << "\n";
  for (size_t i = 0; i < x.size(); ++i) o << "1 " << i << "\n";
  std::vector<VtkScalar> all = {{"radius", radius}};
  all.insert(all.end(), scalars.begin(), scalars.end());
  Scalars(o, path, x.size(), all);
  io::WriteFileAtomic(path, o.str());
}

void WriteVtkPolyline(const std::string& path, const std::vector<Vec3>& points,
                      const std::vector<VtkScalar>& scalars) {
  std::ostringstream o;
  Header(o, points);
  o << "LINES 1 " << points.size() + 1 << "\n" << points.size();
  for (size_t i = 0; i < points.size(); ++i) o << " " << i;
  o << "\n";
  Scalars(o, path, points.size(), scalars);
  io::WriteFileAtomic(path, o.str());
}

}  // namespace burdencal::sim
