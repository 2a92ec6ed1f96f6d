//! The diagnoses table: one row per diagnosis of a finished job. The scheduler's housekeeping
//! task is its only writer after creation, so a diagnosis advances once per step even when
//! several requests read it.

use serde::{Deserialize, Serialize};
use wire::DiagnosisState;

use crate::{now, Error, Result, Store};

#[derive(Clone, Debug, Serialize, Deserialize, sqlx::FromRow)]
pub struct DiagnosisRow {
    pub id: String,
    pub job_id: String,
    pub created_at: f64,
    pub updated_at: f64,
    #[sqlx(try_from = "String")]
    pub state: DiagnosisState,
    pub options_json: String,
    pub plan_json: String,
    pub recal_job_id: Option<String>,
    pub report_json: Option<String>,
    pub error: Option<String>,
}

/// What a step of a diagnosis changes.
#[derive(Clone, Debug)]
pub struct DiagnosisUpdate {
    pub state: DiagnosisState,
    pub plan_json: Option<String>,
    pub recal_job_id: Option<String>,
    pub report_json: Option<String>,
    pub error: Option<String>,
}

impl DiagnosisUpdate {
    /// A step to `state` that changes nothing else.
    pub fn new(state: DiagnosisState) -> Self {
        Self {
            state,
            plan_json: None,
            recal_job_id: None,
            report_json: None,
            error: None,
        }
    }
}

impl Store {
    pub async fn create_diagnosis(
        &self,
        id: &str,
        job_id: &str,
        options_json: &str,
        plan_json: &str,
    ) -> Result<()> {
        let t = now();
        sqlx::query(
            "INSERT INTO diagnoses (id, job_id, created_at, updated_at, state, options_json, plan_json) \
             VALUES (?, ?, ?, ?, 'probing', ?, ?)",
        )
        .bind(id)
        .bind(job_id)
        .bind(t)
        .bind(t)
        .bind(options_json)
        .bind(plan_json)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    pub async fn get_diagnosis(&self, id: &str) -> Result<DiagnosisRow> {
        sqlx::query_as::<_, DiagnosisRow>("SELECT * FROM diagnoses WHERE id = ?")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::NotFound(format!("diagnosis {id}")))
    }

    /// The newest diagnosis of a job.
    pub async fn latest_diagnosis(&self, job_id: &str) -> Result<DiagnosisRow> {
        sqlx::query_as::<_, DiagnosisRow>(
            "SELECT * FROM diagnoses WHERE job_id = ? ORDER BY created_at DESC, id LIMIT 1",
        )
        .bind(job_id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| Error::NotFound(format!("diagnosis of job {job_id}")))
    }

    /// Diagnoses still waiting for cases.
    pub async fn active_diagnoses(&self) -> Result<Vec<DiagnosisRow>> {
        Ok(sqlx::query_as::<_, DiagnosisRow>(
            "SELECT * FROM diagnoses WHERE state IN ('probing', 'recalibrating') ORDER BY created_at",
        )
        .fetch_all(&self.pool)
        .await?)
    }

    /// Moves a diagnosis on; fields left `None` keep their value.
    pub async fn update_diagnosis(&self, id: &str, u: &DiagnosisUpdate) -> Result<()> {
        let r = sqlx::query(
            "UPDATE diagnoses SET state = ?, updated_at = ?, plan_json = COALESCE(?, plan_json), \
             recal_job_id = COALESCE(?, recal_job_id), report_json = COALESCE(?, report_json), \
             error = COALESCE(?, error) WHERE id = ?",
        )
        .bind(u.state.as_str())
        .bind(now())
        .bind(&u.plan_json)
        .bind(&u.recal_job_id)
        .bind(&u.report_json)
        .bind(&u.error)
        .bind(id)
        .execute(&self.pool)
        .await?;
        if r.rows_affected() == 0 {
            return Err(Error::NotFound(format!("diagnosis {id}")));
        }
        Ok(())
    }
}
