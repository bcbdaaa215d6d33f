dq_add_test(perception cloud LIBS dq_perception)
dq_add_test(perception voxel LIBS dq_perception)
dq_add_test(perception cache LIBS dq_perception)
