#!/usr/bin/env bash
# The Kubernetes Indexed Job of docs/campaigns.md (tools/k8s/skein-campaign-job.yaml,
# which the docs show as it is) validated against the Kubernetes API schema with
# kubernetes-validate from PyPI (strict: unknown fields rejected), and a broken copy
# refused, so the check can fail. Usage: tools/k8s/check.sh PYTHON_VENV_DIR
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=${1:?a virtual environment directory}
[ -x "$venv/bin/kubernetes-validate" ] || "$venv/bin/pip" install -q --disable-pip-version-check "kubernetes-validate==1.*"
manifest=tools/k8s/skein-campaign-job.yaml
"$venv/bin/kubernetes-validate" --strict "$manifest"
broken=$(mktemp --suffix=.yaml)
trap 'rm -f "$broken"' EXIT
sed 's/parallelism: 16/parallelism: sixteen/; s/completions: 16/completionz: 16/' "$manifest" > "$broken"
if "$venv/bin/kubernetes-validate" --strict --quiet "$broken" >/dev/null 2>&1; then
  echo "kubernetes-validate accepted a broken manifest"; exit 1
fi
echo "a broken copy (parallelism: sixteen, a misspelt completions) is refused"
"$venv/bin/python" - <<'PY'
import re, pathlib
doc = pathlib.Path("docs/campaigns.md").read_text()
block = re.search(r"```yaml\n(.*?)```", doc[doc.index("### Kubernetes (Indexed Job)"):], re.S).group(1)
assert block == pathlib.Path("tools/k8s/skein-campaign-job.yaml").read_text(), \
    "docs/campaigns.md's Kubernetes block differs from tools/k8s/skein-campaign-job.yaml"
print("docs/campaigns.md shows tools/k8s/skein-campaign-job.yaml as it is")
PY
