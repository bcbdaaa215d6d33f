// Compiled only so that cmake/dq_pch.h has a target that builds it (cmake/DqPch.cmake).
