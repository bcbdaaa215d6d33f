#include "pcl_read.h"

#include <pcl/io/ply_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

namespace dq::testing {

bool pcl_read_ply(const std::string& path, std::vector<float>* out, std::string* err) {
  pcl::PointCloud<pcl::PointXYZRGB> c;
  if (pcl::io::loadPLYFile(path, c) != 0) {
    *err = "pcl::io::loadPLYFile failed on " + path;
    return false;
  }
  out->clear();
  for (const auto& p : c.points) out->insert(out->end(), {p.x, p.y, p.z, float(p.r), float(p.g), float(p.b)});
  return true;
}

}  // namespace dq::testing
