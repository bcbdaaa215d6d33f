dq_add_test(deploy ensemble LIBS dq_deploy)
dq_add_test(deploy safety LIBS dq_deploy)
dq_add_test(deploy protocol LIBS dq_deploy)
