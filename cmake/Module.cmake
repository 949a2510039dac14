# Shared compile settings: warnings (errors in CI), sanitizers.
add_library(vn_options INTERFACE)
target_compile_options(vn_options INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wold-style-cast -Wcast-align
  -Woverloaded-virtual -Wconversion -Wsign-conversion -Wnull-dereference -Wdouble-promotion
  -Wformat=2 -Wimplicit-fallthrough)
if(VN_WERROR)
  target_compile_options(vn_options INTERFACE -Werror)
endif()
if(VN_SANITIZE)
  target_compile_options(vn_options INTERFACE -fsanitize=${VN_SANITIZE} -fno-omit-frame-pointer
    -fno-sanitize-recover=all)
  target_link_options(vn_options INTERFACE -fsanitize=${VN_SANITIZE})
endif()

# vn_module(NAME SOURCES ... DEPS ...): a static library vn_NAME rooted at src/ for includes
# ("core/time.hpp"), with the project's warnings.
function(vn_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_library(vn_${name} STATIC ${ARG_SOURCES})
  target_include_directories(vn_${name} PUBLIC ${CMAKE_SOURCE_DIR}/src)
  target_link_libraries(vn_${name} PUBLIC ${ARG_DEPS} PRIVATE vn_options)
endfunction()

# vn_test(NAME [THREADED] SOURCES ... DEPS ...): a GoogleTest executable registered with ctest.
# THREADED tests also run under ThreadSanitizer (label "threaded", built by target threaded_tests).
if(NOT TARGET threaded_tests)
  add_custom_target(threaded_tests)
endif()
function(vn_test name)
  cmake_parse_arguments(ARG "THREADED" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  set(labels unit)
  if(ARG_THREADED)
    set(labels threaded)
    add_dependencies(threaded_tests ${name})
  endif()
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gmock GTest::gtest_main vn_options)
  target_compile_definitions(${name} PRIVATE VN_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  include(GoogleTest)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${labels}" ENVIRONMENT
    "ASAN_OPTIONS=detect_leaks=1:abort_on_error=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1;TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1")
endfunction()

# vn_bench(NAME SOURCES ... DEPS ...): a Google Benchmark executable under bench/.
function(vn_bench name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} benchmark::benchmark vn_options)
endfunction()

# vn_add_subdirs(GLOB_PATTERNS...): adds every matching folder that has a CMakeLists.txt, except
# those whose name is in VN_SKIP_DIRS (a developer convenience for building part of the tree).
set(VN_SKIP_DIRS "" CACHE STRING "Folder names under src/, tests/unit/, bench/, fuzz/ to skip")
function(vn_add_subdirs)
  file(GLOB dirs LIST_DIRECTORIES true ${ARGN})
  list(SORT dirs)
  foreach(dir IN LISTS dirs)
    get_filename_component(name ${dir} NAME)
    if(EXISTS ${dir}/CMakeLists.txt AND NOT name IN_LIST VN_SKIP_DIRS)
      add_subdirectory(${dir})
    endif()
  endforeach()
endfunction()
