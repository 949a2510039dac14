# Install rules and the Debian package (issue 7 item 8): binaries (apps/*/CMakeLists.txt install
# them), the dashboard, a default config and a systemd unit (Type=notify with a watchdog).
include(GNUInstallDirs)

# The dashboard is built (web/build.js: copy + strip, plain Node, what `npm run build` runs)
# into the build tree and installed from there; without Node the sources are installed as they
# are (they run unbuilt).
find_program(VN_NODE node)
set(VN_WEB_SOURCES ${CMAKE_SOURCE_DIR}/web/index.html ${CMAKE_SOURCE_DIR}/web/app.js
                   ${CMAKE_SOURCE_DIR}/web/style.css ${CMAKE_SOURCE_DIR}/web/build.js)
if(VN_NODE)
  add_custom_command(
    OUTPUT ${CMAKE_BINARY_DIR}/web/index.html ${CMAKE_BINARY_DIR}/web/app.js
           ${CMAKE_BINARY_DIR}/web/style.css
    COMMAND ${VN_NODE} ${CMAKE_SOURCE_DIR}/web/build.js --out ${CMAKE_BINARY_DIR}/web
    DEPENDS ${VN_WEB_SOURCES}
    COMMENT "Building the dashboard (web/build.js)")
  add_custom_target(vn_web ALL DEPENDS ${CMAKE_BINARY_DIR}/web/index.html)
  install(DIRECTORY ${CMAKE_BINARY_DIR}/web/ DESTINATION ${CMAKE_INSTALL_DATADIR}/vision-nav/web)
else()
  install(FILES ${CMAKE_SOURCE_DIR}/web/index.html ${CMAKE_SOURCE_DIR}/web/app.js
                ${CMAKE_SOURCE_DIR}/web/style.css DESTINATION ${CMAKE_INSTALL_DATADIR}/vision-nav/web)
endif()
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
