# mps2-an385 (Cortex-M3) images for QEMU: the firmware, the filter-vector/cost image and the arithmetic image.
set(IMUARM_MPS2_LD ${CMAKE_CURRENT_SOURCE_DIR}/mps2.ld)
find_program(IMUARM_ARM_SIZE arm-none-eabi-size)

foreach(image imuarm_fw_mps2 imuarm_fw_mps2_vectors imuarm_fw_mps2_arith)
  # start-up and board code as sources, not from an archive, so the vector table is always linked in
  if(image STREQUAL imuarm_fw_mps2)
    add_executable(${image} main.c startup.c board.c)
    target_link_libraries(${image} PRIVATE imuarm_fw_emul)
  elseif(image STREQUAL imuarm_fw_mps2_vectors)
    add_executable(${image} vectors_main.c startup.c board.c)
    target_link_libraries(${image} PRIVATE imuarm_fw_vectors)
  else()
    # + - * / sqrt on seeded operand pairs, printed for tests/test_firmware_qemu.py to recompute on the host
    add_executable(${image} arith_main.c startup.c board.c)
  endif()
  target_link_libraries(${image} PRIVATE imuarm_fw imuarm_core_flags m)
  set_target_properties(${image} PROPERTIES SUFFIX .elf LINK_DEPENDS ${IMUARM_MPS2_LD})
  target_link_options(${image} PRIVATE -T${IMUARM_MPS2_LD} -Wl,-Map=${CMAKE_CURRENT_BINARY_DIR}/${image}.map)
  if(IMUARM_ARM_SIZE)
    add_custom_command(TARGET ${image} POST_BUILD COMMAND ${IMUARM_ARM_SIZE} $<TARGET_FILE:${image}> VERBATIM)
  endif()
endforeach()
