add_subdirectory(vision-nav)
add_subdirectory(vision-nav-vio)
