#include "hw/backend.h"

namespace dq::hw {

bool have_sim_backend() {
#ifdef DQ_HAVE_SIM
  return true;
#else
  return false;
#endif
}

}  // namespace dq::hw
