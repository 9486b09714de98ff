"""Downloads of the study's data for analysts: every export of ``analysis.exports`` as one zip.

* ``GET /api/exports.zip`` - scores (long, wide, by condition; CSV and SPSS .sav with labels),
  item-level answers, crossing metrics, interview notes, exclusions and the codebook, built
  from the database as it is now. Refused in blind mode (the files name the conditions).
"""

from __future__ import annotations

import io
import tempfile
import zipfile
from datetime import UTC, datetime
from pathlib import Path

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import Response

from study_app.api.auth import ApiUser, is_blind
from study_app.api.deps import DbDep, StudyDep

router = APIRouter(prefix="/api", tags=["exports"])


@router.get(
    "/exports.zip",
    response_class=Response,
    responses={200: {"content": {"application/zip": {}}, "description": "the exports, zipped"}},
)
def download_exports(request: Request, db: DbDep, study: StudyDep, _user: ApiUser) -> Response:
    """Every export of the current study, zipped."""
    if is_blind(request):
        raise HTTPException(
            status_code=403, detail="the exports name the conditions; switch blind mode off"
        )
    from analysis.exports import export_dataset
    from study_app.services import manifest
    from study_app.services.dataset import load_study_dataset

    assert study.id is not None
    dataset = load_study_dataset(db=db, study_id=study.id)
    buffer = io.BytesIO()
    with tempfile.TemporaryDirectory() as folder:
        written = export_dataset(dataset, folder)
        # The zip carries its checksums and the protocol hash (SHA256SUMS, manifest.json).
        manifest.write(Path(folder), kind="export", protocol_sha256=dataset.protocol_hash)
        names = [*sorted(written), manifest.SUMS_NAME, manifest.MANIFEST_NAME]
        with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            for name in names:
                archive.write(Path(folder) / name, arcname=name)
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M")
    return Response(
        buffer.getvalue(),
        media_type="application/zip",
        headers={
            "Content-Disposition": f'attachment; filename="{study.name}-exports-{stamp}.zip"',
            "Cache-Control": "no-store",
        },
    )
