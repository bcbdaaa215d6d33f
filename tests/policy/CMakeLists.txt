dq_add_test(policy diffusion LIBS dq_policy)
dq_add_test(policy sparse_conv LIBS dq_policy)
dq_add_test(policy layers LIBS dq_policy)
dq_add_test(policy policy LIBS dq_policy TIMEOUT 600)
