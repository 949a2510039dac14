# Install rules and the Debian package (issue 7 item 8): binaries (apps/*/CMakeLists.txt install
# them), the dashboard, a default config and a systemd unit (Type=notify with a watchdog).
include(GNUInstallDirs)

install(DIRECTORY ${CMAKE_SOURCE_DIR}/web/ DESTINATION ${CMAKE_INSTALL_DATADIR}/vision-nav/web
        PATTERN "node_modules" EXCLUDE)
# /etc and the systemd unit dir are absolute on purpose: the service reads exactly these paths
# whatever the prefix (DESTDIR staging still applies).
install(FILES ${CMAKE_SOURCE_DIR}/packaging/vision-nav.yaml DESTINATION /etc/vision-nav)
configure_file(${CMAKE_SOURCE_DIR}/packaging/vision-nav.service
               ${CMAKE_BINARY_DIR}/packaging/vision-nav.service @ONLY)
install(FILES ${CMAKE_BINARY_DIR}/packaging/vision-nav.service
        DESTINATION /lib/systemd/system)

set(CPACK_PACKAGE_NAME "vision-nav")
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_CONTACT "vision-nav maintainers")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "GPS-free optical flow / VIO source for ArduPilot, PX4 and iNav")
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION "misc")
# Configure with -DCMAKE_INSTALL_PREFIX=/usr for a .deb (the unit names the binary by full path).
set(CPACK_PACKAGING_INSTALL_PREFIX ${CMAKE_INSTALL_PREFIX})
# The default config is the operator's file: dpkg keeps local edits on upgrade. CPack's DEB
# generator takes conffiles only as an extra control file (there is no CONFFILES variable).
file(WRITE ${CMAKE_BINARY_DIR}/packaging/conffiles "/etc/vision-nav/vision-nav.yaml\n")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA ${CMAKE_BINARY_DIR}/packaging/conffiles)
include(CPack)
