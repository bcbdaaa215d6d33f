#include "core/error.h"
#include "sim/internal/tasks.h"
namespace dq::sim::internal {
std::unique_ptr<Task> make_open_jar() { throw dq::Error("open_jar: not implemented yet"); }
}
#include "sim/internal/operators.h"
namespace dq::sim::internal {
std::unique_ptr<ScriptedOperator> make_open_jar_operator(const Task&, const Cell&, Rng) { throw dq::Error("open_jar: not implemented yet"); }
}
