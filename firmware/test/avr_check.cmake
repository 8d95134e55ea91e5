# 16-bit-int check: compile the portable firmware (HAL, drivers, app) and the core's framing for an AVR
# (int is 16 bits there, as on PIC18). Any warning fails: implicit int promotions that are harmless on a
# 32-bit MCU (a byte shifted by 8, a sum of uint16_t) show up here as -Wconversion / -Woverflow warnings.
# Usage: cmake -DAVR_GCC=... -DFW=firmware -DCORE=core -DOUT=dir -P avr_check.cmake
file(MAKE_DIRECTORY ${OUT})
set(sources
  ${FW}/hal/i2c_recover.c ${FW}/drivers/adxl345.c ${FW}/drivers/itg3200.c ${FW}/drivers/hmc58x3.c
  ${FW}/app/app.c ${FW}/app/commands.c ${FW}/app/sampler.c ${FW}/app/selftest.c ${FW}/app/tx.c
  ${FW}/app/calblob.c
  ${CORE}/src/frame.c ${CORE}/src/messages.c)
set(flags -mmcu=atmega2560 -std=c99 -Os -ffp-contract=off -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Werror
  -I${FW}/hal -I${FW}/drivers -I${FW}/app -I${CORE}/include)
foreach(src ${sources})
  get_filename_component(name ${src} NAME_WE)
  execute_process(COMMAND ${AVR_GCC} ${flags} -c ${src} -o ${OUT}/${name}.o RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "avr-gcc (16-bit int) rejects ${src}:\n${err}")
  endif()
endforeach()
# A 16-bit int is what the check is about: make sure the compiler really has one.
file(WRITE ${OUT}/int16.c "typedef char int_is_16_bits[sizeof(int) == 2 ? 1 : -1];\n")
execute_process(COMMAND ${AVR_GCC} -mmcu=atmega2560 -c ${OUT}/int16.c -o ${OUT}/int16.o RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "avr-gcc does not have a 16-bit int")
endif()
list(LENGTH sources n)
message(STATUS "avr-gcc: ${n} files compile with 16-bit int and -Wconversion -Werror")
