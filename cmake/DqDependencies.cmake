# Finds every dependency; on failure stops with the Debian package to install.
# scripts/install-deps.sh installs all of them.

macro(dq_require found_var package)
  if(NOT ${found_var})
    message(FATAL_ERROR
      "dq: missing dependency: install the Debian package '${package}' "
      "(or run: sudo scripts/install-deps.sh)")
  endif()
endmacro()

find_package(Threads REQUIRED)

find_package(Eigen3 3.4 QUIET NO_MODULE)
dq_require(Eigen3_FOUND libeigen3-dev)

find_package(ZLIB QUIET)
dq_require(ZLIB_FOUND zlib1g-dev)

# SHA-256 (core/hash.h) through libcrypto.
find_package(OpenSSL QUIET COMPONENTS Crypto)
dq_require(OpenSSL_FOUND libssl-dev)

find_package(PNG QUIET)
dq_require(PNG_FOUND libpng-dev)

find_package(fmt QUIET)
dq_require(fmt_FOUND libfmt-dev)

find_package(nlohmann_json 3 QUIET)
dq_require(nlohmann_json_FOUND nlohmann-json3-dev)

find_package(CLI11 QUIET)
dq_require(CLI11_FOUND libcli11-dev)

find_package(yaml-cpp QUIET)
dq_require(yaml-cpp_FOUND libyaml-cpp-dev)

# MPI must come before PCL: VTK's exported targets fail to configure otherwise.
find_package(MPI QUIET COMPONENTS CXX)
dq_require(MPI_CXX_FOUND "libopenmpi-dev openmpi-bin")

find_package(OpenCV QUIET COMPONENTS core imgproc imgcodecs videoio)
dq_require(OpenCV_FOUND libopencv-dev)

find_package(PCL 1.12 QUIET COMPONENTS common filters)
dq_require(PCL_FOUND libpcl-dev)

find_package(Ceres QUIET)
dq_require(Ceres_FOUND libceres-dev)

find_package(NLopt QUIET)
dq_require(NLopt_FOUND libnlopt-cxx-dev)

find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse)
find_library(CHOLMOD_LIBRARY cholmod)
if(CHOLMOD_INCLUDE_DIR AND CHOLMOD_LIBRARY)
  set(SuiteSparse_FOUND TRUE)
endif()
dq_require(SuiteSparse_FOUND libsuitesparse-dev)

find_package(assimp QUIET)
dq_require(assimp_FOUND libassimp-dev)

# Boost.Beast (header-only) for the WebXR teleop server (lib/hw/xr_server.cc).
find_package(Boost 1.74 QUIET)
dq_require(Boost_FOUND libboost-dev)

find_path(MUJOCO_INCLUDE_DIR mujoco/mujoco.h)
find_library(MUJOCO_LIBRARY mujoco)
if(MUJOCO_INCLUDE_DIR AND MUJOCO_LIBRARY)
  set(MuJoCo_FOUND TRUE)
  add_library(dq::mujoco UNKNOWN IMPORTED)
  set_target_properties(dq::mujoco PROPERTIES
    IMPORTED_LOCATION ${MUJOCO_LIBRARY}
    INTERFACE_INCLUDE_DIRECTORIES ${MUJOCO_INCLUDE_DIR})
endif()
dq_require(MuJoCo_FOUND libmujoco-dev)

find_package(OpenGL QUIET COMPONENTS EGL OpenGL)
if(OpenGL_EGL_FOUND)
  set(DQ_EGL_FOUND TRUE)
endif()
dq_require(DQ_EGL_FOUND "libegl-dev libgl-dev")

find_library(MODBUS_LIBRARY modbus)
find_path(MODBUS_INCLUDE_DIR modbus.h PATH_SUFFIXES modbus)
if(MODBUS_LIBRARY AND MODBUS_INCLUDE_DIR)
  set(Modbus_FOUND TRUE)
  add_library(dq::modbus UNKNOWN IMPORTED)
  set_target_properties(dq::modbus PROPERTIES
    IMPORTED_LOCATION ${MODBUS_LIBRARY}
    INTERFACE_INCLUDE_DIRECTORIES ${MODBUS_INCLUDE_DIR})
endif()
dq_require(Modbus_FOUND libmodbus-dev)

# The SpaceMouse daemon's client library (Debian's is built with X11, so its header needs Xlib's).
find_library(SPNAV_LIBRARY spnav)
find_path(SPNAV_INCLUDE_DIR spnav.h)
find_path(X11_XLIB_INCLUDE_DIR X11/Xlib.h)
if(SPNAV_LIBRARY AND SPNAV_INCLUDE_DIR AND X11_XLIB_INCLUDE_DIR)
  set(Spnav_FOUND TRUE)
  add_library(dq::spnav UNKNOWN IMPORTED)
  set_target_properties(dq::spnav PROPERTIES
    IMPORTED_LOCATION ${SPNAV_LIBRARY}
    INTERFACE_INCLUDE_DIRECTORIES "${SPNAV_INCLUDE_DIR};${X11_XLIB_INCLUDE_DIR}")
endif()
dq_require(Spnav_FOUND "libspnav-dev libx11-dev")

# The dataset exports (lib/exports): Blosc for zarr's chunks, libhdf5's C API for robomimic
# files (the serial build, as python3-h5py uses; Debian's default pkg-config entry is OpenMPI's).
find_library(BLOSC_LIBRARY blosc)
find_path(BLOSC_INCLUDE_DIR blosc.h)
if(BLOSC_LIBRARY AND BLOSC_INCLUDE_DIR)
  set(Blosc_FOUND TRUE)
  add_library(dq::blosc UNKNOWN IMPORTED)
  set_target_properties(dq::blosc PROPERTIES IMPORTED_LOCATION ${BLOSC_LIBRARY}
                        INTERFACE_INCLUDE_DIRECTORIES ${BLOSC_INCLUDE_DIR})
endif()
dq_require(Blosc_FOUND libblosc-dev)
find_library(HDF5_C_LIBRARY hdf5 PATHS /usr/lib/x86_64-linux-gnu/hdf5/serial NO_DEFAULT_PATH)
find_library(HDF5_C_LIBRARY hdf5)
find_path(HDF5_C_INCLUDE_DIR hdf5.h PATHS /usr/include/hdf5/serial NO_DEFAULT_PATH)
find_path(HDF5_C_INCLUDE_DIR hdf5.h)
if(HDF5_C_LIBRARY AND HDF5_C_INCLUDE_DIR)
  set(Hdf5_FOUND TRUE)
  add_library(dq::hdf5 UNKNOWN IMPORTED)
  set_target_properties(dq::hdf5 PROPERTIES IMPORTED_LOCATION ${HDF5_C_LIBRARY}
                        INTERFACE_INCLUDE_DIRECTORIES ${HDF5_C_INCLUDE_DIR})
endif()
dq_require(Hdf5_FOUND libhdf5-dev)

# Optional, not Debian packages: the Flexiv RDK 1.x (the Rizon arm, hw/flexiv_arm.cc; 2.x changed the
# API and is not supported) and Intel's librealsense2 (RealSense cameras, hw/realsense_camera.cc).
# Without it, a rig camera with driver: realsense is refused in one line.
find_package(flexiv_rdk CONFIG QUIET)
if(flexiv_rdk_FOUND AND flexiv_rdk_VERSION VERSION_GREATER_EQUAL 1.5 AND flexiv_rdk_VERSION VERSION_LESS 2.0)
  set(DQ_FLEXIV_RDK TRUE)
  message(STATUS "Flexiv RDK ${flexiv_rdk_VERSION}: the Flexiv arm driver is built")
elseif(flexiv_rdk_FOUND)
  message(STATUS "Flexiv RDK ${flexiv_rdk_VERSION} found, but dq's driver is for 1.5 .. 1.x: not built")
else()
  message(STATUS "Flexiv RDK not found: the Flexiv arm driver is not built (rig arms with driver: flexiv are refused)")
endif()
find_package(realsense2 CONFIG QUIET)
if(realsense2_FOUND)
  message(STATUS "librealsense2 ${realsense2_VERSION}: RealSense cameras are built")
else()
  message(STATUS "librealsense2 not found: RealSense cameras are not built (rig cameras with driver: realsense are refused)")
endif()

if(DQ_BUILD_TESTS)
  find_package(GTest QUIET)
  dq_require(GTest_FOUND "libgtest-dev libgmock-dev")
  # The Python reader test uses Debian's python3 with numpy and PIL (not a pyenv/venv python).
  if(NOT Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(Python3 QUIET COMPONENTS Interpreter)
  dq_require(Python3_FOUND python3)
  execute_process(COMMAND ${Python3_EXECUTABLE} -c "import numpy, PIL"
                  RESULT_VARIABLE _py_mods OUTPUT_QUIET ERROR_QUIET)
  if(NOT _py_mods EQUAL 0)
    set(DQ_PY_MODULES_FOUND FALSE)
  else()
    set(DQ_PY_MODULES_FOUND TRUE)
  endif()
  dq_require(DQ_PY_MODULES_FOUND "python3-numpy python3-pil (for ${Python3_EXECUTABLE})")
  # The exports' tests open them with the field's readers: h5py, zarr (Debian's), and npm packages under node.
  execute_process(COMMAND ${Python3_EXECUTABLE} -c "import h5py, zarr"
                  RESULT_VARIABLE _py_export_mods OUTPUT_QUIET ERROR_QUIET)
  if(_py_export_mods EQUAL 0)
    set(DQ_PY_EXPORT_MODULES_FOUND TRUE)
  endif()
  dq_require(DQ_PY_EXPORT_MODULES_FOUND "python3-h5py python3-zarr (for ${Python3_EXECUTABLE})")
  find_program(DQ_NODE node)
  find_program(DQ_NPM npm)
  if(DQ_NODE AND DQ_NPM)
    set(DQ_NODE_FOUND TRUE)
  endif()
  dq_require(DQ_NODE_FOUND "nodejs npm")
endif()
if(DQ_BUILD_BENCH)
  find_package(benchmark QUIET)
  dq_require(benchmark_FOUND libbenchmark-dev)
endif()
