#!/usr/bin/env bash
# Install and package (issue 7 item 8): `cmake --install` into a staging root and `cpack -G DEB`,
# then run the installed binary from there: its default config validates, the simulator runs,
# and the unit file points at the installed paths. Usage: test_install.sh BUILD_DIR
set -euo pipefail
build=$1
stage=$(mktemp -d)
trap 'rm -rf "$stage"' EXIT
fail() { echo "test_install: $*" >&2; exit 1; }

unit_src="$build/packaging/vision-nav.service"
[[ -f $unit_src ]] || fail "no configured unit at $unit_src"
bin=$(sed -n 's/^ExecStart=\([^ ]*\).*/\1/p' "$unit_src")
[[ $bin == /*/bin/vision-nav ]] || fail "ExecStart binary '$bin' is not <prefix>/bin/vision-nav"
prefix=${bin%/bin/vision-nav}

DESTDIR="$stage/root" cmake --install "$build" --prefix "$prefix" >/dev/null
root="$stage/root"
for f in "$prefix/bin/vision-nav" /etc/vision-nav/vision-nav.yaml /lib/systemd/system/vision-nav.service \
  "$prefix/share/vision-nav/web/index.html" "$prefix/lib/libvision-nav-engine-sdk.a"; do
  [[ -e $root$f ]] || fail "not installed: $f"
done
grep -q '^Type=notify' "$root/lib/systemd/system/vision-nav.service" || fail "unit is not Type=notify"
grep -q "^ExecStart=$prefix/bin/vision-nav run --config /etc/vision-nav/vision-nav.yaml" \
  "$root/lib/systemd/system/vision-nav.service" || fail "unit ExecStart does not run the installed binary"

# The installed binary, from the staging root.
"$root$bin" check-config "$root/etc/vision-nav/vision-nav.yaml" >"$stage/check.txt" 2>&1 ||
  { cat "$stage/check.txt"; fail "the installed default config does not validate"; }
"$root$bin" sim --fast --quiet --duration 1 --json "$stage/sim.json" >/dev/null 2>&1 ||
  fail "the installed binary cannot run the simulator"
grep -q '"velocityRmsMS"' "$stage/sim.json" || fail "sim summary has no velocity figure"

# The Debian package: contents, dependencies found by dpkg-shlibdeps, and a binary that runs.
(cd "$stage" && cpack -G DEB --config "$build/CPackConfig.cmake" -B "$stage/pkg" >"$stage/cpack.txt" 2>&1) ||
  { tail -20 "$stage/cpack.txt"; fail "cpack -G DEB failed"; }
deb=$(ls "$stage"/pkg/*.deb | head -1)
[[ -f $deb ]] || fail "no .deb produced"
dpkg-deb -c "$deb" >"$stage/contents.txt"
grep -q "\.$prefix/bin/vision-nav$" "$stage/contents.txt" || fail ".deb lacks $prefix/bin/vision-nav"
grep -q "\./lib/systemd/system/vision-nav.service$" "$stage/contents.txt" || fail ".deb lacks the unit"
depends=$(dpkg-deb -f "$deb" Depends)
[[ $depends == *libopencv* ]] || fail ".deb Depends lacks OpenCV: '$depends'"
dpkg-deb --ctrl-tarfile "$deb" | tar -xO ./conffiles >"$stage/conffiles"
grep -qx "/etc/vision-nav/vision-nav.yaml" "$stage/conffiles" || fail "the default config is not a conffile"
dpkg-deb -x "$deb" "$stage/deb"
"$stage/deb$bin" check-config "$stage/deb/etc/vision-nav/vision-nav.yaml" >/dev/null 2>&1 ||
  fail "the packaged binary does not run"
echo "test_install: installed and packaged $(basename "$deb") ($(du -h "$deb" | cut -f1)); Depends: $depends"
