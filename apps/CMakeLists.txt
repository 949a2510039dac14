add_subdirectory(vision-nav)
