# Builds the shared libraries of the project's cell-model FMUs, one per model and
# FMI version. Driven by biobot_cosim/fmi/build.py (`biobot-cosim fmu build`), which
# generates each model's model_variables.h and model descriptions into GEN_DIR and
# zips the results into .fmu files.
cmake_minimum_required(VERSION 3.16)
project(biobot_cell_fmus C)

set(MODELS "LandCardiomyocyte;HillTwitch;DifferenceController" CACHE STRING "models to build (folders under fmus/)")
set(GEN_DIR "${CMAKE_BINARY_DIR}/generated" CACHE PATH "generated headers, one folder per model")
set(FMI_HEADERS_DIR "" CACHE PATH "folder holding fmi2Functions.h and fmi3Functions.h (fmpy ships them)")

if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

foreach(model IN LISTS MODELS)
  # a model outside this folder (an imported one) names its folder in MODEL_DIR_<model>
  if(DEFINED MODEL_DIR_${model})
    set(model_src ${MODEL_DIR_${model}})
  else()
    set(model_src ${CMAKE_CURRENT_SOURCE_DIR}/${model})
  endif()
  foreach(version 2 3)
    set(target ${model}_fmi${version})
    add_library(${target} SHARED
      ${model_src}/model.c
      framework/cosim_framework.c
      framework/value_access.c
      framework/fmi${version}Functions.c)
    target_include_directories(${target} PRIVATE
      ${GEN_DIR}/${model} framework ${FMI_HEADERS_DIR})
    target_compile_options(${target} PRIVATE -Wall -Wextra -Werror -O2)
    target_compile_definitions(${target} PRIVATE _GNU_SOURCE)
    target_link_libraries(${target} PRIVATE m)
    set_target_properties(${target} PROPERTIES
      OUTPUT_NAME ${model}
      PREFIX ""
      C_STANDARD 11
      C_VISIBILITY_PRESET default
      LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fmi${version}/${model})
  endforeach()
endforeach()

# The importer-side batch exchange (biobot_cosim/fmi/native): not an FMU, built here so that one set-up
# step compiles every native piece. biobot_cosim/fmi/build.py passes the folder; copies of fmus/ built by the
# tests leave it out.
set(IMPORTER_SOURCES "" CACHE PATH "folder holding batch_exchange.c; empty: not built")
if(IMPORTER_SOURCES)
  add_library(batch_exchange SHARED ${IMPORTER_SOURCES}/batch_exchange.c)
  target_compile_options(batch_exchange PRIVATE -Wall -Wextra -Werror -O2)
  set_target_properties(batch_exchange PROPERTIES
    PREFIX ""
    C_STANDARD 11
    LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/native)
endif()
