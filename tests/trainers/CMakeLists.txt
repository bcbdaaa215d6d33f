dq_add_test(trainers policy_data LIBS dq_trainers)
dq_add_test(trainers train LIBS dq_trainers)
# 2-rank mpirun of the dq binary against one process.
dq_add_test(trainers mpi_train LIBS dq_trainers)
target_compile_definitions(test_trainers_mpi_train PRIVATE DQ_BIN="$<TARGET_FILE:dq>" DQ_MPIEXEC="${MPIEXEC_EXECUTABLE}")
add_dependencies(test_trainers_mpi_train dq)
