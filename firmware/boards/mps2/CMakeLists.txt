# mps2-an385 (Cortex-M3) images for QEMU: the firmware, the filter-vector/cost image and the arithmetic image.
set(IMUARM_MPS2_LD ${CMAKE_CURRENT_SOURCE_DIR}/mps2.ld)
find_program(IMUARM_ARM_SIZE arm-none-eabi-size)
# Double add/subtract and int/float -> double of our own instead of libgcc's, whose __aeabi_dsub mis-rounds
# (softfp_aeabi.c says how). As sources of every image, never from an archive: defined before libgcc is searched,
# they keep its _arm_addsubdf3.o out of the link (nm/the link map show it absent).
set(IMUARM_MPS2_SOFTFP ${CMAKE_CURRENT_SOURCE_DIR}/softfp.c ${CMAKE_CURRENT_SOURCE_DIR}/softfp_aeabi.c)

foreach(image imuarm_fw_mps2 imuarm_fw_mps2_vectors imuarm_fw_mps2_arith)
  # start-up and board code as sources, not from an archive, so the vector table is always linked in
  if(image STREQUAL imuarm_fw_mps2)
    add_executable(${image} main.c startup.c board.c ${IMUARM_MPS2_SOFTFP})
    target_link_libraries(${image} PRIVATE imuarm_fw_emul)
  elseif(image STREQUAL imuarm_fw_mps2_vectors)
    add_executable(${image} vectors_main.c startup.c board.c ${IMUARM_MPS2_SOFTFP})
    target_link_libraries(${image} PRIVATE imuarm_fw_vectors)
  else()
    # + - * / sqrt on seeded operand pairs, printed for tests/test_firmware_qemu.py to recompute on the host
    add_executable(${image} arith_main.c startup.c board.c ${IMUARM_MPS2_SOFTFP})
  endif()
  target_link_libraries(${image} PRIVATE imuarm_fw imuarm_core_flags m)
  set_target_properties(${image} PROPERTIES SUFFIX .elf LINK_DEPENDS ${IMUARM_MPS2_LD})
  target_link_options(${image} PRIVATE -T${IMUARM_MPS2_LD} -Wl,-Map=${CMAKE_CURRENT_BINARY_DIR}/${image}.map)
  if(IMUARM_ARM_SIZE)
    add_custom_command(TARGET ${image} POST_BUILD COMMAND ${IMUARM_ARM_SIZE} $<TARGET_FILE:${image}> VERBATIM)
  endif()
endforeach()
# The filter's hottest helper: -O2 instead of the image's -Os saves 3 % of the 9D update for 0.2 KB of flash.
set_source_files_properties(softfp.c PROPERTIES COMPILE_OPTIONS -O2)
