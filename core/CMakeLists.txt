# The C99 core shared by firmware and host, its one set of compile flags, and its tests.

# imuarm_core_flags: the flags every build of core/ sources uses (host, extension, MCU). Link it PRIVATE.
# No fast-math and no FMA contraction, so that host and device compute bit-identical numbers.
add_library(imuarm_core_flags INTERFACE)
target_compile_options(imuarm_core_flags INTERFACE
  $<$<COMPILE_LANGUAGE:C>:-std=c99 -ffp-contract=off -fno-fast-math>
  -Wall -Wextra -Wpedantic -Wshadow -Wconversion
  $<$<BOOL:${IMUARM_WERROR}>:-Werror>)

# One source list, so that the firmware build can compile the same files: add new core modules here.
set(IMUARM_CORE_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/src/frame.c
  ${CMAKE_CURRENT_SOURCE_DIR}/src/messages.c
  ${CMAKE_CURRENT_SOURCE_DIR}/src/ekf6.c
  ${CMAKE_CURRENT_SOURCE_DIR}/src/ahrs.c
  ${CMAKE_CURRENT_SOURCE_DIR}/src/law.c
  ${CMAKE_CURRENT_SOURCE_DIR}/src/calib.c
  ${CMAKE_CURRENT_SOURCE_DIR}/src/limits.c
  ${CMAKE_CURRENT_SOURCE_DIR}/src/imu_math.c
  CACHE INTERNAL "C sources of the core")

add_library(imuarm_core STATIC ${IMUARM_CORE_SOURCES})
target_include_directories(imuarm_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(imuarm_core PRIVATE imuarm_core_flags)
# The filters call sqrt (and, in the float build, sinf/atan2f/...): on glibc libm must be named on the link line.
find_library(IMUARM_LIBM m)
if(IMUARM_LIBM)
  target_link_libraries(imuarm_core PUBLIC ${IMUARM_LIBM})
endif()

if(IMUARM_BUILD_TESTS)
  set(IMUARM_VECTORS ${PROJECT_SOURCE_DIR}/tests/vectors/frames.txt)
  foreach(name test_frame test_messages test_vectors test_ekf6 test_ahrs test_law test_calib test_limits test_imu_math)
    add_executable(${name} test/${name}.c test/check.c)
    target_link_libraries(${name} PRIVATE imuarm_core imuarm_core_flags)
    add_test(NAME core.${name} COMMAND ${name} ${IMUARM_VECTORS})
  endforeach()
endif()
